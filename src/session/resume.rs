//! `mamstm run --resume runs/<id>`: rebuilds the session state of a run from its directory —
//! the last Q-table checkpoint plus the journal records written after it, replayed into the
//! agent — so that no learning is lost. The run's stored input.json is used; a current
//! input.json whose spaces or mask differ is refused, naming what changed.

use super::journal::layout::{INPUT, INPUT_MASK, JOURNAL, RunDir};
use super::journal::{checkpoint, lines, plan};
use super::plan::MoietyPlan;
use super::record::{STEP_SCHEMA, StepRecord};
use crate::config::agent_kind::AgentKind;
use crate::config::input::{Input, Mode};
use crate::config::settings::Settings;
use crate::geom::Pose;
use crate::learn::{Agent, Transition};
use serde::Deserialize;
use std::path::Path;

pub use super::setup::{MoietyResume, ResumeState};

/// Just the schema of a line, read before the rest.
#[derive(Deserialize)]
struct Head {
    schema: u32,
}

/// The journal's records; a torn last line is reported in `notes`, any other bad line is an
/// error naming its number.
pub fn read_records(dir: &RunDir, notes: &mut Vec<String>) -> Result<Vec<StepRecord>, String> {
    let p = dir.file(JOURNAL);
    let l = lines::read_lines(&p)?;
    if l.torn_bytes > 0 {
        notes.push(format!(
            "{JOURNAL}: dropped a torn last line ({} bytes: the record of the manipulation in flight when the process died)",
            l.torn_bytes
        ));
    }
    // No capacity from the line count: a file of tiny bad lines would reserve gigabytes before
    // its first line is refused.
    let mut recs = Vec::new();
    for (i, line) in l.iter().enumerate() {
        let bad = |m: String| format!("{} line {}: {m}", p.display(), i + 1);
        let h: Head = serde_json::from_str(line).map_err(|e| bad(format!("not a record: {e}")))?;
        if h.schema != STEP_SCHEMA {
            return Err(bad(format!("record schema {}, this build reads {STEP_SCHEMA}", h.schema)));
        }
        let r: StepRecord = serde_json::from_str(line).map_err(|e| bad(format!("not a record: {e}")))?;
        if r.n != i as u64 + 1 {
            return Err(bad(format!("record n = {}, expected {}", r.n, i + 1)));
        }
        recs.push(r);
    }
    Ok(recs)
}

fn mode_of(name: &str) -> Option<Mode> {
    [Mode::Vertical, Mode::Lateral].into_iter().find(|m| m.name() == name)
}

/// The transition a record learnt from.
pub fn transition(r: &StepRecord) -> Transition {
    Transition {
        state: r.state,
        action: r.action,
        goal_vec_nm: r.goal_vec_nm,
        disp_nm: r.disp_nm,
        rot_deg: r.rot_deg,
    }
}

/// An agent of `mode` from its checkpoint plus the later records; (agent, replayed, mismatches).
fn rebuild(
    dir: &RunDir,
    cp: &checkpoint::Checkpoint,
    input: &Input,
    (species, mode): (usize, Mode),
    seed: u64,
    recs: &[StepRecord],
    marks: &[u64],
) -> Result<(Agent, usize, usize), String> {
    let mut a = Agent::try_new(input, mode, seed)?;
    a.species = species;
    let through = match cp.table_of(species, mode.name()) {
        Some(t) => {
            // A model agent's older checkpoints name a table of zeros: it keeps none now.
            match (&t.file, a.kind()) {
                (Some(f), AgentKind::Paper) => a.load_table(&dir.file(f))?,
                (None, AgentKind::Paper) => {
                    return Err(format!(
                        "{}: the run's agent is \"paper\" but its checkpoint names no table (q-{}-<n>.bin)",
                        dir.file(super::journal::layout::CHECKPOINT).display(),
                        checkpoint::file_stem(species, mode.name())
                    ));
                }
                (_, AgentKind::Model) => {}
            }
            match (&t.effects, a.kind()) {
                (Some(e), _) => a.load_effects(&dir.file(e))?,
                (None, AgentKind::Model) if t.through_n > 0 => {
                    return Err(format!(
                        "{}: the run's agent is \"model\" but its checkpoint holds no statistics file (e-{}-<n>.bin)",
                        dir.file(super::journal::layout::CHECKPOINT).display(),
                        checkpoint::file_stem(species, mode.name())
                    ));
                }
                _ => {}
            }
            t.through_n
        }
        None => 0,
    };
    let (mut replayed, mut mismatches, mut prev) = (0, 0, 0);
    for r in recs.iter().filter(|r| r.mode == mode.name() && r.species == species) {
        if r.action >= a.actions.len() || r.state >= a.states.len() {
            return Err(format!(
                "{JOURNAL}: record {} has state {} / action {} outside the space",
                r.n, r.state, r.action
            ));
        }
        a.mark_tried(r.action);
        let act = a.actions.action(r.action);
        a.landings.record(&act, r.goal_vec_nm, r.disp_nm);
        if r.n > through {
            // The tip changes the user marked after the checkpoint and before this record.
            for _ in marks.iter().filter(|&&m| m >= through.max(prev) && m < r.n) {
                a.mark_tip_change();
            }
            prev = r.n;
            let l = a.learn(&transition(r)).map_err(|e| format!("{JOURNAL}: record {}: {e}", r.n))?;
            replayed += 1;
            mismatches += usize::from(l.q_after.to_bits() != r.q_after.to_bits());
        }
    }
    // Marked after this agent's last record: it applies to its next manipulation.
    for _ in marks.iter().filter(|&&m| m >= through.max(prev)) {
        a.mark_tip_change();
    }
    Ok((a, replayed, mismatches))
}

/// A moiety's state from its records (None when it has none); a goal reached by the last record
/// counts as reached, as the loop would have counted it before the next manipulation.
fn moiety_state(recs: &[&StepRecord], n_goals: usize, radius_nm: f64, cyclic: bool) -> Option<MoietyResume> {
    let last = recs.last()?;
    let (mut reached, mut prev, mut since) = (0usize, 0usize, 0u32);
    for r in recs {
        // Goal indices only move forward (wrapping when cyclic): the steps are goals reached.
        let step = (r.goal_index + n_goals - prev.min(n_goals)) % n_goals.max(1);
        if step > 0 {
            reached += step;
            since = 0;
        }
        prev = r.goal_index;
        since += 1;
    }
    let (g, a) = (last.goal_nm, &last.after);
    if (g.0 - a.x_nm).hypot(g.1 - a.y_nm) < radius_nm {
        reached += 1;
        since = 0;
        prev += 1;
        if cyclic && prev >= n_goals {
            prev = 0;
        }
    }
    Some(MoietyResume {
        goal_index: prev.min(n_goals),
        reached,
        since_goal: since,
        pose: Pose {
            x: last.after.x_nm,
            y: last.after.y_nm,
            theta_deg: last.after.theta_deg,
        },
    })
}

/// The manipulation counts after which the user marked a tip change (events.jsonl), in order.
fn tip_marks(dir: &RunDir) -> Vec<u64> {
    let Ok(l) = lines::read_lines(&dir.file(super::journal::layout::EVENTS)) else {
        return Vec::new();
    };
    l.iter()
        .filter_map(|line| serde_json::from_str::<serde_json::Value>(line).ok())
        .filter(|v| v["kind"] == "tip_change_marked")
        .filter_map(|v| v["after_n"].as_u64())
        .collect()
}

/// A mode switch made after the last record (it applies from the next manipulation).
fn switched_after(dir: &RunDir, n: u64) -> Option<Mode> {
    let l = lines::read_lines(&dir.file(super::journal::layout::EVENTS)).ok()?;
    l.iter()
        .rev()
        .filter_map(|line| serde_json::from_str::<serde_json::Value>(line).ok())
        .filter(|v| v["kind"] == "mode_switched" && v["after_n"].as_u64() == Some(n))
        .find_map(|v| v["mode"].as_str().and_then(mode_of))
}

/// Rebuilds the state of a run (read-only: torn tails are cut when the journal reopens).
pub fn load(dir: &RunDir, input: &Input, plan: &plan::Plan) -> Result<ResumeState, String> {
    load_species(dir, input, &[], plan)
}

/// [`load`] for a mixed build: `species` are the inputs of species 1, 2, … (species 0 is
/// `input`); each species gets its agents back from its own records and checkpoint tables.
pub fn load_species(dir: &RunDir, input: &Input, species: &[Input], plan: &plan::Plan) -> Result<ResumeState, String> {
    let mut notes = Vec::new();
    let recs = read_records(dir, &mut notes)?;
    let n = recs.last().map_or(0, |r| r.n);
    if let Some(r) = recs.iter().find(|r| mode_of(&r.mode).is_none()) {
        return Err(format!("{JOURNAL} line {}: unknown mode {:?}", r.n, r.mode));
    }
    let inputs: Vec<&Input> = std::iter::once(input).chain(species).collect();
    if let Some(r) = recs.iter().find(|r| r.species >= inputs.len()) {
        return Err(format!(
            "{JOURNAL} line {}: species {} is not in the run (it has {})",
            r.n,
            r.species,
            inputs.len()
        ));
    }
    let (mut agents, mut replayed, mut mismatches, mut last_n) = (Vec::new(), 0, 0, vec![0u64; 2 * inputs.len()]);
    let cp = checkpoint::read(dir)?;
    journal_covers_checkpoint(&cp, n)?;
    let marks = tip_marks(dir);
    if let Some(t) = cp.tables.iter().find(|t| t.species >= inputs.len()) {
        return Err(format!(
            "checkpoint.json: table {} is of species {}, not in the run",
            t.file.as_deref().or(t.effects.as_deref()).unwrap_or("?"),
            t.species
        ));
    }
    for (s, inp) in inputs.iter().enumerate() {
        for m in [Mode::Vertical, Mode::Lateral] {
            let used = recs.iter().rev().find(|r| r.mode == m.name() && r.species == s).map(|r| r.n);
            if used.is_none() && cp.table_of(s, m.name()).is_none() {
                continue;
            }
            let slot = s * 2 + m as usize;
            last_n[slot] = used.unwrap_or(0);
            // A fresh stream of draws per segment: the seed moves on with the record count.
            let seed = plan.seed.wrapping_add(slot as u64).wrapping_add(n.wrapping_mul(0x9E37_79B9_7F4A_7C15));
            let (a, r, mm) = rebuild(dir, &cp, inp, (s, m), seed, &recs, &marks)?;
            agents.push(a);
            replayed += r;
            mismatches += mm;
        }
    }
    if mismatches > 0 {
        notes.push(format!(
            "{mismatches} replayed records gave another Q(s, a) than journalled (table and journal disagree)"
        ));
    }
    let laps = if plan.cyclic { 1 } else { plan.laps.max(1) as usize };
    let moieties: Vec<Option<MoietyResume>> = (0..plan.moieties.len())
        .map(|i| {
            let mine: Vec<&StepRecord> = recs.iter().filter(|r| r.moiety == i).collect();
            moiety_state(&mine, plan.moieties[i].goals.len() * laps, input.raw.goal.radius_nm, plan.cyclic)
        })
        .collect();
    if let Some(r) = recs.iter().find(|r| r.moiety >= plan.moieties.len()) {
        return Err(format!("{JOURNAL} line {}: moiety {} is not in the plan", r.n, r.moiety));
    }
    let last = recs.last();
    let mode = switched_after(dir, n)
        .or_else(|| last.and_then(|r| mode_of(&r.mode)))
        .unwrap_or(input.raw.mode);
    let epsilon = last.map_or(input.raw.q_learning.epsilon, |r| r.epsilon);
    Ok(ResumeState {
        goals_reached: moieties.iter().flatten().map(|m| m.reached as u64).sum(),
        agents,
        moieties,
        mode,
        epsilon,
        species_modes: species_modes(&recs, &inputs, (mode, epsilon)),
        manipulations: n,
        last_n,
        replayed,
        mismatches,
        notes,
    })
}

/// Per species of a mixed build, the mode and ε it goes on with: its last record's (the very
/// last record's species takes `last`, which includes a mode switch made after it), else its
/// input's. Empty for a single species.
fn species_modes(recs: &[StepRecord], inputs: &[&Input], last: (Mode, f64)) -> Vec<(Mode, f64)> {
    if inputs.len() < 2 {
        return Vec::new();
    }
    let final_species = recs.last().map(|r| r.species);
    (0..inputs.len())
        .map(|s| match recs.iter().rev().find(|r| r.species == s) {
            _ if final_species == Some(s) => last,
            Some(r) => (mode_of(&r.mode).unwrap_or(inputs[s].raw.mode), r.epsilon),
            None => (inputs[s].raw.mode, inputs[s].raw.q_learning.epsilon),
        })
        .collect()
}

/// Refuses a journal shorter than the checkpoint (emptied, deleted or cut): replaying it would
/// restart the numbering and the goals while the table keeps the lost learning.
fn journal_covers_checkpoint(cp: &checkpoint::Checkpoint, n: u64) -> Result<(), String> {
    match cp.tables.iter().find(|t| t.through_n > n) {
        Some(t) => Err(format!(
            "refusing to resume: {} holds {n} records but checkpoint.json's {} table ({}) covers records up to {}: \
             the journal was emptied, deleted or cut; restore it from a backup, or start a new run from the table with --load-q",
            JOURNAL,
            t.mode,
            t.file.as_deref().or(t.effects.as_deref()).unwrap_or("?"),
            t.through_n
        )),
        None => Ok(()),
    }
}

/// Paths where two JSON values differ (`a.b[3]: x → y`).
fn diff(path: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
    use serde_json::Value::{Array, Object};
    match (a, b) {
        (Object(x), Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for k in keys {
                let null = serde_json::Value::Null;
                diff(&format!("{path}.{k}"), x.get(k).unwrap_or(&null), y.get(k).unwrap_or(&null), out);
            }
        }
        (Array(x), Array(y)) if x.len() != y.len() => out.push(format!("{path}: {} → {} entries", x.len(), y.len())),
        (Array(x), Array(y)) => x
            .iter()
            .zip(y)
            .enumerate()
            .for_each(|(i, (p, q))| diff(&format!("{path}[{i}]"), p, q, out)),
        _ if a != b => out.push(format!("{path}: {a} → {b}")),
        _ => {}
    }
}

/// What changed between two inputs in the spaces and mask (empty: same learning problem).
pub fn space_changes(stored: &Input, current: &Input) -> Vec<String> {
    // Masks compared as the pairs they resolve to (a run directory keeps them written out).
    let (a, b) = (
        serde_json::to_value(stored.resolved()).unwrap_or_default(),
        serde_json::to_value(current.resolved()).unwrap_or_default(),
    );
    let mut out = Vec::new();
    for key in ["state_space", "action_space", "mask"] {
        diff(key, &a[key], &b[key], &mut out);
    }
    out
}

/// The run's stored input.json. Its mask file, if it names one, is read from the run directory's
/// copy (`input-mask.json`), never from a path outside the directory.
fn stored_input(dir: &RunDir) -> anyhow::Result<Input> {
    stored_input_named(dir, INPUT)
}

/// The inputs of species 1, 2, … of a mixed build (`input-s<k>.json`, consecutive from 1).
fn stored_species(dir: &RunDir) -> anyhow::Result<Vec<Input>> {
    let mut out = Vec::new();
    for k in 1..=super::journal::layout::MAX_SPECIES {
        let name = super::journal::layout::species_input(k);
        if !dir.file(&name).is_file() {
            break;
        }
        out.push(stored_input_named(dir, &name)?);
    }
    Ok(out)
}

/// A stored input file of the run directory (see [`stored_input`]).
fn stored_input_named(dir: &RunDir, name: &str) -> anyhow::Result<Input> {
    use crate::config::input::{InputFile, MaskFile};
    let path = dir.file(name);
    let text = crate::util::read_member_text(&path).map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))?;
    let raw: InputFile = crate::config::parse_json(&text).map_err(|e| e.in_file(&path))?;
    let original = raw.mask.clone();
    let mut confined = raw;
    if let MaskFile::PerMode(pm) = &original
        && [&pm.vertical, &pm.lateral]
            .iter()
            .any(|m| matches!(m.as_ref(), MaskFile::Path(p) if p != "all" && !p.starts_with("builtin:")))
    {
        // New runs keep their masks as pairs; a per-mode mask naming files is not ours.
        anyhow::bail!(
            "{}: mask names files outside the run directory; only files inside a run directory are read on resume",
            path.display()
        );
    }
    if let MaskFile::Path(m) = &original
        && m != "all"
        && !m.starts_with("builtin:")
    {
        let copy = dir.member(INPUT_MASK).map_err(anyhow::Error::msg)?;
        if !copy.is_file() {
            anyhow::bail!(
                "{}: mask = {m:?} names a file outside the run directory and the run holds no copy of it ({INPUT_MASK}); \
                 only files inside a run directory are read on resume",
                path.display()
            );
        }
        confined.mask = MaskFile::Path(INPUT_MASK.into());
    }
    let mut input = confined.validate(&dir.path).map_err(|e| e.in_file(&path))?;
    input.raw.mask = original;
    input.path = Some(path);
    Ok(input)
}

/// What a run directory gives back for a resume: its stored input, the settings to run it with,
/// its plan and the learning state to restore. The launcher builds the session from it.
pub struct Recovered {
    /// The run's own input.json (the learning space it was started with).
    pub input: Input,
    /// A mixed build's species 1, 2, … inputs (`input-s<k>.json`); empty otherwise.
    pub species: Vec<Input>,
    /// The current settings, with the runs directory pointing at the run's parent.
    pub settings: Settings,
    /// The moieties and their goals, each starting where it was last seen.
    pub moieties: Vec<MoietyPlan>,
    /// Whether the goal list repeats, the laps and the seed of the run.
    pub cyclic: bool,
    /// Laps of the goal list (0 = until stopped).
    pub laps: u32,
    /// The run's seed.
    pub seed: u64,
    /// How its first moiety is found (again, when it was never moved).
    pub locate: crate::session::setup::Locate,
    /// The learning state and counters to restore.
    pub state: ResumeState,
    /// The run directory.
    pub dir: RunDir,
}

/// Recovers a run from its directory; refuses a run still running or a changed space.
/// `input` is the current input.json (compared with the stored one when it exists), `config`
/// the settings file.
pub fn prepare(path: &Path, input_path: &Path, config: &Path) -> anyhow::Result<Recovered> {
    // Before anything of the run is read: a second process is refused here.
    let dir = RunDir::lock(path).map_err(anyhow::Error::msg)?;
    let input = stored_input(&dir)?;
    let species = stored_species(&dir)?;
    // A mixed build's inputs come from its structure, species by species: its copies are what
    // it goes on with, and the current input.json need not be any of them.
    if input_path.exists() && species.is_empty() {
        let current = Input::load(input_path)?;
        let changes = space_changes(&input, &current);
        if !changes.is_empty() {
            anyhow::bail!(
                "refusing to resume {}: {} changes the learning space: {}",
                path.display(),
                input_path.display(),
                changes.join("; ")
            );
        }
    }
    let mut settings = crate::config::files::load_settings(config)?;
    settings.check_input(&input).map_err(|e| e.in_file(&dir.file(INPUT)))?;
    // The run stays where it is, whatever the runs directory setting says.
    settings.journal.runs_dir = path.parent().map_or(".".into(), |p| p.display().to_string());
    let plan = plan::read(&dir).map_err(anyhow::Error::msg)?;
    for (k, sp) in species.iter().enumerate() {
        let name = super::journal::layout::species_input(k + 1);
        settings.check_input(sp).map_err(|e| e.in_file(&dir.file(&name)))?;
    }
    let state = load_species(&dir, &input, &species, &plan).map_err(anyhow::Error::msg)?;
    let mut moieties = plan.moiety_plans();
    // Simulated surfaces are rebuilt with each moiety where it was last seen.
    for (p, m) in moieties.iter_mut().zip(&state.moieties) {
        if let Some(m) = m {
            p.position_nm = (m.pose.x, m.pose.y);
        }
    }
    Ok(Recovered {
        input,
        species,
        settings,
        moieties,
        cyclic: plan.cyclic,
        laps: plan.laps,
        seed: plan.seed,
        locate: plan.locate,
        state,
        dir,
    })
}
