//! The run journal: an [`Observer`] that writes every step record to `journal.jsonl` (fsync'd
//! before the next manipulation starts), events to `events.jsonl`, Q-table checkpoints (written
//! on a thread of their own during the run, `background.rs`) and `status.json` into the run
//! directory. See docs/journal.md.

pub mod background;
pub mod checkpoint;
pub mod images;
pub mod layout;
pub mod lines;
pub mod lock;
pub mod plan;
pub mod status;

use self::checkpoint::Checkpoint;
use self::layout::{CONFIG, EVENTS, INPUT, JOURNAL, RunDir, now_s};
use self::lines::{LineLog, Sink};
use self::status::Status;
use super::event::Event;
use super::observer::Observer;
use super::record::StepRecord;
use super::setup::{Outcome, SessionConfig};
use crate::config::input::Mode;
use crate::learn::Agent;
use std::path::Path;
use std::time::{Duration, Instant};

/// Schema of event lines.
pub const EVENT_SCHEMA: u32 = 1;

/// Two observers in turn: the journal, then the front-end's.
pub struct Both<A, B>(pub A, pub B);

impl<A: Observer, B: Observer> Observer for Both<A, B> {
    fn step(&mut self, record: &StepRecord, agent: &Agent) -> Result<(), String> {
        let a = self.0.step(record, agent);
        self.1.step(record, agent).and(a)
    }
    fn event(&mut self, event: &Event) -> Result<(), String> {
        let a = self.0.event(event);
        self.1.event(event).and(a)
    }
    fn finish(&mut self, agents: &[&Agent], outcome: &Outcome) -> Result<(), String> {
        let a = self.0.finish(agents, outcome);
        self.1.finish(agents, outcome).and(a)
    }
    fn scan(&mut self, image: &crate::image::ScanImage, n: u64, purpose: crate::image::ScanPurpose) -> Result<Option<String>, String> {
        let a = self.0.scan(image, n, purpose);
        let b = self.1.scan(image, n, purpose);
        let (a, b) = (a?, b?);
        Ok(match (a, b) {
            (Some(x), Some(y)) => Some(format!("{x}; {y}")),
            (x, y) => x.or(y),
        })
    }
    fn goals(&mut self, moieties: &[crate::session::plan::MoietyPlan], cyclic: bool) -> Result<(), String> {
        let a = self.0.goals(moieties, cyclic);
        self.1.goals(moieties, cyclic).and(a)
    }
    fn stopped_short(&mut self, why: &str) {
        self.0.stopped_short(why);
        self.1.stopped_short(why);
    }
    fn unrecorded(&mut self, tail: &crate::instrument::ledger::Tally) {
        self.0.unrecorded(tail);
        self.1.unrecorded(tail);
    }
}

/// Durations of journal appends (write + fdatasync).
#[derive(Debug, Clone, Copy, Default)]
pub struct AppendStats {
    /// Appends done.
    pub count: u64,
    /// Their total time.
    pub total: Duration,
    /// The slowest.
    pub max: Duration,
}

impl AppendStats {
    fn add(&mut self, d: Duration) {
        self.count += 1;
        self.total += d;
        self.max = self.max.max(d);
    }

    /// A one-line summary.
    pub fn describe(&self) -> String {
        let mean = if self.count == 0 {
            0.0
        } else {
            self.total.as_secs_f64() * 1e3 / self.count as f64
        };
        format!(
            "journal: {} records appended, fsync'd write {mean:.3} ms mean, {:.3} ms max",
            self.count,
            self.max.as_secs_f64() * 1e3
        )
    }
}

/// The journal of one run directory.
pub struct Journal {
    dir: RunDir,
    steps: LineLog,
    events: LineLog,
    /// Records not yet on disk (a failed append is retried before the next record).
    pending: Vec<(usize, u64, String)>,
    every: u64,
    /// The scans kept under `images/` (`[journal] save_images`, `images_max_mib`).
    images: images::Images,
    status: Status,
    cp: Checkpoint,
    /// Last journalled record n per agent slot (species × 2 + mode).
    learnt: Vec<u64>,
    /// Record n the checkpoint covers per agent slot.
    saved: Vec<u64>,
    /// The agent of the slot learnt since its checkpoint.
    dirty: Vec<bool>,
    stats: AppendStats,
    /// A user can free space and resume (TUI); a headless run stops instead.
    interactive: bool,
    writer: background::Writer,
    /// Why the work stopped short (a build): the final state is `stopped_short`.
    short: Option<String>,
}

impl Drop for Journal {
    fn drop(&mut self) {
        lock::release(&self.dir.path);
    }
}

impl std::fmt::Debug for Journal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Journal").field("dir", &self.dir).field("status", &self.status).finish()
    }
}

fn io_err(path: &Path, e: std::io::Error) -> String {
    format!("{}: {e}", path.display())
}

impl Journal {
    /// Creates a new run directory under `runs_dir` with copies of the input, config and plan.
    pub fn create(runs_dir: &Path, cfg: &SessionConfig) -> Result<Self, String> {
        let dir = RunDir::create(runs_dir)?;
        // The masks written out as pairs: a resume reads the same space without reading any file
        // outside the run directory (runs from before kept a copy, input-mask.json).
        let input = serde_json::to_vec_pretty(&cfg.input.resolved()).map_err(|e| e.to_string())?;
        let wr = |name: &str, b: &[u8]| crate::util::atomic_write(&dir.file(name), b).map_err(|e| io_err(&dir.file(name), e));
        wr(INPUT, &input)?;
        for (k, sp) in cfg.species.iter().enumerate() {
            let bytes = serde_json::to_vec_pretty(&sp.resolved()).map_err(|e| e.to_string())?;
            wr(&layout::species_input(k + 1), &bytes)?;
        }
        wr(CONFIG, toml::to_string(&cfg.settings).map_err(|e| e.to_string())?.as_bytes())?;
        plan::write(&dir, &plan::Plan::of(cfg)).map_err(|e| io_err(&dir.file(layout::PLAN), e))?;
        layout::record_launch(&dir).map_err(|e| io_err(&dir.file(layout::LAUNCH), e))?;
        let j = Self::open(dir, cfg, Status::running(now_s()), Checkpoint::default())?;
        j.write_status()?;
        Ok(j)
    }

    /// Reopens a run directory to continue it: cuts torn tails, then appends.
    pub fn reopen(dir: RunDir, cfg: &SessionConfig) -> Result<Self, String> {
        let r = cfg.resume.as_ref().ok_or("reopen without a resume state")?;
        lock::hold(&dir.path)?;
        for name in [JOURNAL, EVENTS] {
            let p = dir.file(name);
            let l = lines::read_lines(&p)?;
            if l.torn_bytes > 0 {
                lines::cut(&p, l.good_len).map_err(|e| io_err(&p, e))?;
            }
        }
        remove_stale_temporaries(&dir);
        let old = status::read(&dir)?;
        let mut st = Status::running(now_s());
        if let Some(o) = &old {
            st.started_s = o.started_s;
            st.segments = o.segments + 1;
        }
        st.manipulations = r.manipulations;
        st.goals_reached = r.goals_reached;
        let config_name = format!("config-segment-{}.toml", st.segments);
        let toml = toml::to_string(&cfg.settings).map_err(|e| e.to_string())?;
        crate::util::atomic_write(&dir.file(&config_name), toml.as_bytes()).map_err(|e| io_err(&dir.file(&config_name), e))?;
        layout::record_launch(&dir).map_err(|e| io_err(&dir.file(layout::LAUNCH), e))?;
        let cp = checkpoint::read(&dir)?;
        remove_unreferenced_tables(&dir, &cp);
        let mut j = Self::open(dir, cfg, st, cp)?;
        for (k, &n) in r.last_n.iter().enumerate().take(j.learnt.len()) {
            let m = if k % 2 == 0 { Mode::Vertical } else { Mode::Lateral };
            j.learnt[k] = n;
            j.saved[k] = j.cp.table_of(k / 2, m.name()).map_or(0, |t| t.through_n);
            j.dirty[k] = j.learnt[k] > j.saved[k];
        }
        j.write_status()?;
        for n in &r.notes {
            j.event(&Event::Info(format!("resume: {n}")))?;
        }
        Ok(j)
    }

    fn open(dir: RunDir, cfg: &SessionConfig, status: Status, cp: Checkpoint) -> Result<Self, String> {
        let open = |name: &str| LineLog::open(&dir.file(name)).map_err(|e| io_err(&dir.file(name), e));
        Ok(Self {
            steps: open(JOURNAL)?,
            events: open(EVENTS)?,
            pending: Vec::new(),
            every: cfg.settings.journal.checkpoint_every,
            images: images::Images::open(&dir, &cfg.settings.journal),
            status,
            cp,
            learnt: vec![0; slots(cfg)],
            saved: vec![0; slots(cfg)],
            dirty: vec![false; slots(cfg)],
            stats: AppendStats::default(),
            interactive: cfg.interactive,
            writer: background::Writer::default(),
            short: None,
            dir,
        })
    }

    /// The run directory.
    pub fn dir(&self) -> &RunDir {
        &self.dir
    }

    /// Append timings so far.
    pub fn stats(&self) -> AppendStats {
        self.stats
    }

    /// Marks the run failed when the session never started (e.g. the instrument is unreachable).
    pub fn failed_before_start(mut self, why: &str) {
        self.status.state = "failed".into();
        self.status.message = Some(why.into());
        let _ = self.event(&Event::Error(why.into()));
        let _ = self.touch();
    }

    /// Replaces the journal's writer (fault tests inject a failing disk here).
    pub fn inject_step_sink(&mut self, sink: Box<dyn Sink>, len: u64) {
        self.steps = LineLog::with_sink(self.steps.path(), sink, len);
    }

    /// Runs `gate` on the checkpoint thread before each background write (tests hold one there).
    pub fn inject_checkpoint_gate(&mut self, gate: background::Gate) {
        self.writer.set_gate(gate);
    }

    /// Takes in a finished background checkpoint: checkpoint.json now names its table.
    fn collect(&mut self, written: Option<background::Written>) -> Result<(), String> {
        let Some(w) = written else { return Ok(()) };
        self.cp = w.result?;
        self.saved[w.slot] = w.through_n;
        self.dirty[w.slot] = self.learnt[w.slot] > w.through_n;
        self.touch()
    }

    /// Writes pending records, oldest first; stops at the first failure.
    fn flush(&mut self) -> Result<(), String> {
        while let Some((k, n, line)) = self.pending.first() {
            let t0 = Instant::now();
            let fate = if self.interactive {
                format!("record {n} kept in memory, written after Resume")
            } else {
                // Nobody can resume a headless run: say what really happens.
                format!(
                    "record {n} is lost: a headless run cannot wait for space, it stops in the safe state; `{}` continues after record {}",
                    layout::resume_command(&self.dir.path),
                    n - 1
                )
            };
            self.steps
                .append(line)
                .map_err(|e| format!("{}: {e} ({fate})", self.steps.path().display()))?;
            self.stats.add(t0.elapsed());
            self.learnt[*k] = *n;
            self.pending.remove(0);
        }
        Ok(())
    }

    fn checkpoint(&mut self, agent: &Agent) -> Result<(), String> {
        let k = agent.slot();
        let n = self.learnt[k];
        checkpoint::save(&self.dir, &mut self.cp, agent, n).map_err(|e| format!("checkpoint: {e}"))?;
        self.saved[k] = n;
        self.dirty[k] = false;
        Ok(())
    }

    fn write_status(&self) -> Result<(), String> {
        status::write(&self.dir, &self.status).map_err(|e| io_err(&self.dir.file(layout::STATUS), e))
    }

    fn touch(&mut self) -> Result<(), String> {
        self.status.last_activity_s = now_s();
        self.write_status()
    }
}

/// Agent slots of a session: two modes per species.
fn slots(cfg: &SessionConfig) -> usize {
    2 * (1 + cfg.species.len())
}

/// Removes temporaries of atomic writes interrupted by a kill (a checkpoint table can be large).
fn remove_stale_temporaries(dir: &RunDir) {
    let Ok(entries) = std::fs::read_dir(&dir.path) else { return };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.contains(".tmp-") {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Removes tables a kill left behind between writing them and pointing checkpoint.json at them.
fn remove_unreferenced_tables(dir: &RunDir, cp: &Checkpoint) {
    let Ok(entries) = std::fs::read_dir(&dir.path) else { return };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let referenced = cp
            .tables
            .iter()
            .any(|t| t.file.as_deref() == Some(name.as_str()) || t.effects.as_deref() == Some(name.as_str()));
        if (name.starts_with("q-") || name.starts_with("e-")) && name.ends_with(".bin") && !referenced {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// An event as a JSON line (None for per-step events: the journal has them).
fn event_line(e: &Event, after_n: u64) -> Option<String> {
    use serde_json::json;
    let (kind, extra) = match e {
        Event::StepDone { .. } => return None,
        Event::GoalReached { moiety, goal, manipulations } => {
            ("goal_reached", json!({"moiety": moiety, "goal": goal, "manipulations": manipulations}))
        }
        Event::MoietyLost { moiety } => ("moiety_lost", json!({"moiety": moiety})),
        Event::PickedUp { moiety } => ("picked_up", json!({"moiety": moiety})),
        Event::FoundOnPath { moiety, at_nm } => ("found_on_path", json!({"moiety": moiety, "at_nm": [at_nm.0, at_nm.1]})),
        Event::Redeposited { moiety, at_nm } => ("redeposited", json!({"moiety": moiety, "at_nm": [at_nm.0, at_nm.1]})),
        Event::TipChangeSuspected { n, since, mode, species } => (
            "tip_change_suspected",
            json!({"n": n, "since": since, "mode": mode.name(), "species": species}),
        ),
        Event::TipChangeMarked { n } => ("tip_change_marked", json!({"n": n})),
        Event::Warning(_) => ("warning", json!({})),
        Event::SafetyRefusal(_) => ("refusal", json!({})),
        Event::ModeSwitched(m) => ("mode_switched", json!({"mode": m.name()})),
        Event::Paused => ("paused", json!({})),
        Event::Resumed => ("resumed", json!({})),
        Event::Aborted => ("aborted", json!({})),
        Event::Finished => ("finished", json!({})),
        Event::Error(_) => ("error", json!({})),
        Event::Info(_) => ("info", json!({})),
    };
    let mut v = json!({"schema": EVENT_SCHEMA, "time_s": now_s(), "after_n": after_n, "kind": kind, "text": e.describe()});
    if let (Some(o), serde_json::Value::Object(x)) = (v.as_object_mut(), extra) {
        o.extend(x);
    }
    Some(v.to_string())
}

fn outcome_state(o: &Outcome) -> (&'static str, Option<String>) {
    match o {
        Outcome::Finished => ("finished", None),
        Outcome::StepLimit => ("step_limit", None),
        Outcome::Aborted => ("aborted", None),
        Outcome::Failed(e) => ("failed", Some(e.clone())),
    }
}

impl Observer for Journal {
    fn step(&mut self, record: &StepRecord, agent: &Agent) -> Result<(), String> {
        let k = agent.slot();
        if k >= self.learnt.len() {
            return Err(format!("journal: agent slot {k} beyond the run's {} species", self.learnt.len() / 2));
        }
        let line = serde_json::to_string(record).map_err(|e| e.to_string())?;
        self.pending.push((k, record.n, line));
        self.dirty[k] = true;
        self.status.manipulations = record.n;
        (self.status.instrument).add_parts(record.instrument_s, record.imaging_s, &record.scans);
        self.flush()?;
        let done = self.writer.poll();
        self.collect(done)?;
        if self.every > 0 && self.learnt[k] - self.saved[k] >= self.every && !self.writer.busy() {
            let n = self.learnt[k];
            self.writer
                .start(&self.dir, &self.cp, agent, n)
                .map_err(|e| format!("checkpoint: cannot start the writer: {e}"))?;
        }
        Ok(())
    }

    fn event(&mut self, event: &Event) -> Result<(), String> {
        let Some(line) = event_line(event, self.status.manipulations) else {
            return Ok(());
        };
        if matches!(event, Event::GoalReached { .. }) {
            self.status.goals_reached += 1;
        }
        self.events.append(&line).map_err(|e| io_err(self.events.path(), e))?;
        self.touch()
    }

    fn goals(&mut self, moieties: &[crate::session::plan::MoietyPlan], cyclic: bool) -> Result<(), String> {
        // The session's lists are whole (laps already expanded): store them as one lap, so a
        // resume continues with the goals as edited, at the same indices.
        let mut p = plan::read(&self.dir)?;
        p.moieties = moieties
            .iter()
            .map(|m| plan::PlanMoiety {
                position_nm: m.position_nm,
                goals: m.goals.clone(),
            })
            .collect();
        if !cyclic {
            p.laps = 1;
        }
        plan::write(&self.dir, &p).map_err(|e| io_err(&self.dir.file("plan.json"), e))
    }

    fn stopped_short(&mut self, why: &str) {
        self.short = Some(why.to_string());
    }
    fn unrecorded(&mut self, tail: &crate::instrument::ledger::Tally) {
        self.status.unrecorded.add(tail);
    }
    fn scan(&mut self, image: &crate::image::ScanImage, n: u64, purpose: crate::image::ScanPurpose) -> Result<Option<String>, String> {
        self.images.save(image, n, purpose)
    }

    fn finish(&mut self, agents: &[&Agent], outcome: &Outcome) -> Result<(), String> {
        let mut first_err = self.flush().err();
        // The instrument is safe already: now wait for a checkpoint in flight.
        let done = self.writer.wait();
        if let Err(e) = self.collect(done) {
            first_err.get_or_insert(e);
        }
        for a in agents {
            // A table that learnt a record the journal lacks would not match its through_n:
            // keep the last checkpoint, the journal replays onto it.
            let unjournalled = self.pending.iter().any(|p| p.0 == a.slot());
            if self.dirty.get(a.slot()).copied().unwrap_or(false)
                && !unjournalled
                && let Err(e) = self.checkpoint(a)
            {
                first_err.get_or_insert(e);
            }
        }
        let summary = self.stats.describe();
        let _ = self.event(&Event::Info(summary));
        let (state, message) = match (outcome, &self.short) {
            (Outcome::Finished, Some(why)) => ("stopped_short", Some(why.clone())),
            _ => outcome_state(outcome),
        };
        self.status.state = state.into();
        self.status.message = message;
        if let Err(e) = self.touch() {
            first_err.get_or_insert(e);
        }
        first_err.map_or(Ok(()), Err)
    }
}
