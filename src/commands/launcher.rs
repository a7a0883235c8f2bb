//! What `run` and `build` share: the session flags, the instrument chosen by `instrument.kind`,
//! the run's endpoint (attach, detach) and the in-process front-end (TUI or headless).

use super::files::Common;
use crate::config::input::Input;
use crate::config::settings::{InstrumentKind, Settings};
use crate::instrument::safety::Guarded;
use crate::learn::Agent;
use crate::session::Event;
use crate::session::director::Director;
use crate::session::journal::{Both, Journal};
use crate::session::record::StepRecord;
use crate::session::run::{MoietyPlan, Observer, Outcome, SessionConfig, spawn_directed};
use crate::session::simulated::{sim_instrument, sim_instrument_species};
use anyhow::bail;
use clap::Args;
use std::path::PathBuf;
use std::time::Duration;

/// The flags of a session, the same for `mamstm run` and `mamstm build`.
#[derive(Debug, Clone, Args)]
pub struct SessionFlags {
    /// Input and config files.
    #[command(flatten)]
    pub common: Common,
    /// No terminal UI: lines on stdout (run: one per manipulation; build: progress, then the report).
    #[arg(long)]
    pub headless: bool,
    /// With --headless: JSON lines instead of text.
    #[arg(long)]
    pub json: bool,
    /// Stop after this many manipulations.
    #[arg(long, value_name = "N")]
    pub max_steps: Option<u64>,
    /// Start from this Q-table (for the mode of input.json).
    #[arg(long, value_name = "FILE")]
    pub load_q: Option<PathBuf>,
    /// Seed of every random draw (default: input.json's q_learning.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// The learning agent, paper or model (default: input.json's `agent`); kept in the run's input.json copy.
    #[arg(long, value_enum, hide_possible_values = true)]
    pub agent: Option<crate::config::agent_kind::AgentKind>,
    /// No pause between manipulations on the simulator.
    #[arg(long)]
    pub fast: bool,
    /// Simulated instrument timing (scan lines, drag speed) in real time.
    #[arg(long, conflicts_with = "fast")]
    pub realtime: bool,
    /// Where run directories go (default: config [journal] runs_dir).
    #[arg(long, value_name = "DIR")]
    pub runs_dir: Option<PathBuf>,
    /// With instrument.kind = "createc": write every STMAFM call and its result to FILE (JSON lines, for replay).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Run in the background (no terminal needed); prints the run id and `mamstm attach <id>`.
    #[arg(long, conflicts_with = "headless")]
    pub detach: bool,
    /// Internal: the background process of `--detach` (no front-end; attach to steer it).
    #[arg(long, hide = true, conflicts_with = "headless")]
    pub host: bool,
}

impl SessionFlags {
    /// A session someone answers (TUI, or a detached run someone can attach to).
    pub fn interactive(&self) -> bool {
        !self.headless
    }

    /// Fails unless the TUI this process would draw has a terminal; `cmd` names the command.
    pub fn check_terminal(&self, cmd: &str) -> anyhow::Result<()> {
        use std::io::IsTerminal;
        if self.interactive() && !self.host && !std::io::stdout().is_terminal() {
            bail!("stdout is not a terminal: the TUI needs one. Use `mamstm {cmd} --headless` (add --json for JSON lines)");
        }
        Ok(())
    }

    /// The session these flags ask for, without moieties (the command adds them): one lap,
    /// `--load-q` checked against input.json's spaces, no pause with --fast or headless.
    pub fn session_config(&self, input: &Input, settings: &Settings, interactive: bool) -> anyhow::Result<SessionConfig> {
        if let Some(q) = &self.load_q {
            let expect = crate::learn::agent::table_header(&input.states, &input.actions, input.raw.mode);
            crate::learn::qtable::QTable::check_file(q, &expect).map_err(|e| anyhow::anyhow!("--load-q: Q-table {e}"))?;
        }
        let ms = if self.fast || (!interactive && self.headless) {
            0
        } else {
            settings.ui.min_interval_ms
        };
        Ok(SessionConfig {
            max_steps: self.max_steps,
            min_interval: Duration::from_millis(ms),
            seed: self.seed.unwrap_or(input.raw.q_learning.seed),
            load_q: self.load_q.iter().map(|p| (input.raw.mode, p.clone())).collect(),
            interactive,
            ..SessionConfig::new(input.clone(), settings.clone())
        })
    }

    /// Sets `--runs-dir` into the settings.
    pub fn apply(&self, settings: &mut Settings) {
        if let Some(d) = &self.runs_dir {
            settings.journal.runs_dir = d.display().to_string();
        }
    }

    /// Sets `--agent` into the input; a Q-table to start from needs the paper agent.
    pub fn apply_agent(&self, input: &mut Input) -> anyhow::Result<()> {
        if let Some(k) = self.agent {
            input.raw.agent = k;
        }
        if self.load_q.is_some() && input.raw.agent == crate::config::agent_kind::AgentKind::Model {
            anyhow::bail!("--load-q: the model agent does not use a Q-table (allowed with agent = \"paper\")");
        }
        Ok(())
    }

    /// The log file of a TUI or detached session (host.log in the run directory when detached).
    pub fn init_log(&self, settings: &Settings, run_dir: Option<&std::path::Path>) -> anyhow::Result<()> {
        use anyhow::Context;
        if !self.interactive() {
            return Ok(());
        }
        let log = match (run_dir, self.host) {
            (Some(d), true) => d.join(crate::host::HOST_LOG),
            _ => PathBuf::from(&settings.journal.runs_dir).join("mamstm.log"),
        };
        crate::ui::logging::init_file_log(&log).with_context(|| format!("log file {}", log.display()))
    }
}

/// Fails before anything is touched when the configured instrument cannot be reached from here.
pub fn precheck(flags: &SessionFlags, settings: &Settings) -> anyhow::Result<()> {
    let createc = settings.instrument.kind == InstrumentKind::Createc;
    if flags.record.is_some() && !createc {
        bail!("--record: only with instrument.kind = \"createc\" (the sim-server has its own --record)");
    }
    if let Some(p) = flags.record.as_ref().filter(|p| p.exists()) {
        bail!("--record {}: the file exists (a transcript is never overwritten)", p.display());
    }
    if createc {
        crate::instrument::createc::check_available(&settings.instrument.createc).map_err(anyhow::Error::msg)?;
    }
    Ok(())
}

/// Forwards step records to the front-end.
struct Forward(tokio::sync::mpsc::Sender<StepRecord>);

impl Observer for Forward {
    fn step(&mut self, record: &StepRecord, _: &Agent) -> Result<(), String> {
        let _ = self.0.try_send(record.clone());
        Ok(())
    }
    fn event(&mut self, _: &Event) -> Result<(), String> {
        Ok(())
    }
    fn finish(&mut self, _: &[&Agent], _: &Outcome) -> Result<(), String> {
        Ok(())
    }
}

/// One session to start: its configuration, journal and (for a build) director.
pub struct Launch<'a> {
    /// Input as loaded.
    pub input: &'a Input,
    /// Settings as loaded (with the command line's changes).
    pub settings: &'a Settings,
    /// The session.
    pub cfg: SessionConfig,
    /// Its journal, opened before the instrument is touched.
    pub journal: Journal,
    /// The flags of the command.
    pub flags: &'a SessionFlags,
    /// The director of a build (None for `run`).
    pub director: Option<Box<dyn Director>>,
    /// The moieties the simulator puts on its surface.
    pub sim_moieties: Vec<MoietyPlan>,
    /// Their species (index into the session's species; empty: all 0).
    pub sim_species: Vec<usize>,
    /// Headless: one line per manipulation (`run`) or progress lines only (`build`).
    pub step_lines: bool,
}

/// How a session ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Ended {
    /// The session's outcome.
    pub outcome: Outcome,
    /// Manipulations it made.
    pub manipulations: u64,
    /// Goals it reached.
    pub goals_reached: u64,
    /// A signal (SIGINT, SIGTERM; Windows' console events) ended the TUI: the exit code says so
    /// (130), as a headless run's does, not as a user's quit.
    pub signalled: bool,
    /// How long the session ran, s (not the time a finished TUI stayed open).
    pub session_s: f64,
    /// The session's instrument time.
    pub instrument_time: crate::instrument::ledger::InstrumentTime,
    /// Of it, the time after its last journal record.
    pub unrecorded: crate::instrument::ledger::InstrumentTime,
}

/// Opens the instrument `instrument.kind` names, runs the session with the endpoint and the
/// front-end (or as a detached host) until it ends.
pub fn launch(l: Launch) -> anyhow::Result<Ended> {
    use anyhow::Context;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let ended = rt.block_on(open_and_drive(l));
    // A session that ignored its abort (see `abort_grace`) must not hold the process at exit.
    rt.shutdown_timeout(Duration::from_secs(5));
    ended
}

/// How long a session may take to end after an abort before the front-end gives up on it: every
/// instrument call is bounded by `instrument.timeout_ms`, and reaching the safe state takes a few.
pub fn abort_grace(settings: &Settings) -> Duration {
    Duration::from_millis(settings.instrument.timeout_ms.saturating_mul(4)).max(Duration::from_secs(10))
}

/// The session's outcome once it has been asked to abort, waiting at most `abort_grace`.
async fn await_aborted(task: &mut tokio::task::JoinHandle<Outcome>, settings: &Settings) -> anyhow::Result<Outcome> {
    let grace = abort_grace(settings);
    match tokio::time::timeout(grace, task).await {
        Ok(r) => r.map_err(|e| anyhow::anyhow!("session task: {e}")),
        Err(_) => bail!(
            "the session did not end within {:.0} s of the abort (a hung instrument call?): the instrument may not be in its safe state, check it",
            grace.as_secs_f64()
        ),
    }
}

async fn open_and_drive(mut l: Launch<'_>) -> anyhow::Result<Ended> {
    let settings = l.settings;
    let timeout = Duration::from_millis(settings.instrument.timeout_ms);
    let guard = |s: &Settings| s.safety.clone();
    match settings.instrument.kind {
        InstrumentKind::Sim => {
            let inst = if l.cfg.species.is_empty() {
                sim_instrument(l.input, settings, &l.sim_moieties, l.cfg.seed, l.flags.realtime)
            } else {
                // A mixed build: each block with its species' geometry and response model.
                let inputs: Vec<&Input> = std::iter::once(&l.cfg.input).chain(&l.cfg.species).collect();
                let blocks: Vec<((f64, f64), usize)> = l
                    .sim_moieties
                    .iter()
                    .enumerate()
                    .map(|(k, m)| (m.position_nm, l.sim_species.get(k).copied().unwrap_or(0)))
                    .collect();
                sim_instrument_species(&inputs, settings, &blocks, l.cfg.seed, l.flags.realtime)
            };
            l.cfg.redeposit = Some(std::sync::Arc::new(inst.handle()));
            drive(Guarded::new(inst, guard(settings), timeout).erased(), l).await
        }
        InstrumentKind::Nanonis => {
            let n = &settings.instrument.nanonis;
            match crate::instrument::nanonis::driver::NanonisInstrument::connect(n, timeout).await {
                Ok(inst) => drive(Guarded::new(inst, guard(settings), timeout).erased(), l).await,
                Err(e) => {
                    let why = format!("cannot connect to Nanonis at {}:{} (control port {})", n.host, n.port, n.control_port);
                    Err(not_started(l.journal, anyhow::Error::from(e).context(why)))
                }
            }
        }
        InstrumentKind::Createc if settings.instrument.createc.transport == crate::config::createc::CreatecTransport::Fake => {
            // A rehearsal: the CreaTec driver over the fake STMAFM on the simulator.
            let sim = sim_instrument(l.input, settings, &l.sim_moieties, l.cfg.seed, l.flags.realtime);
            l.cfg.redeposit = Some(std::sync::Arc::new(sim.handle()));
            let c = &settings.instrument.createc;
            match crate::instrument::createc::open_fake(c, sim, l.flags.record.as_deref()).await {
                Ok(inst) => drive(Guarded::new(inst, guard(settings), timeout).erased(), l).await,
                Err(e) => Err(not_started(l.journal, e.context("cannot open the fake CreaTec STMAFM"))),
            }
        }
        InstrumentKind::Createc => {
            let c = &settings.instrument.createc;
            match crate::instrument::createc::open(c, timeout, l.flags.record.as_deref()).await {
                Ok(inst) => drive(Guarded::new(inst, guard(settings), timeout).erased(), l).await,
                Err(e) => Err(not_started(l.journal, e.context(format!("cannot open CreaTec STMAFM ({})", c.prog_id)))),
            }
        }
    }
}

// journal: the run directory says why the run never started.
fn not_started(journal: Journal, e: anyhow::Error) -> anyhow::Error {
    journal.failed_before_start(&format!("{e:#}"));
    e
}

/// Runs a session on an instrument with the chosen front-end until it ends (one copy for every
/// instrument kind: the session runs on the erased instrument anyway).
async fn drive(inst: Guarded<crate::instrument::erased::AnyInstrument>, l: Launch<'_>) -> anyhow::Result<Ended> {
    let (tx, rx) = tokio::sync::mpsc::channel(1024);
    let run_dir = l.cfg.run_dir.clone();
    let host = l.flags.host;
    let (handle, task) = spawn_directed(inst, l.cfg, Both(l.journal, Forward(tx)), l.director);
    let snaps = handle.snapshots.clone();
    // Every run hosts its endpoint; the in-process front-end reads the same hub as attached ones.
    let (hub, handle, rx, _pump) = crate::host::hub::Hub::start(handle, rx);
    let endpoint = match &run_dir {
        Some(d) => match crate::host::endpoint::serve(hub, d).await {
            Ok(e) => Some(e),
            Err(e) if host => {
                let _ = handle.commander().send(crate::session::Command::Abort).await;
                let _ = task.await;
                bail!("cannot host the run's endpoint: {e}");
            }
            Err(e) => {
                tracing::warn!("not attachable: cannot host the endpoint: {e}");
                crate::util::note_line(&format!("warning: this run cannot be attached: {e}"));
                None
            }
        },
        None => None,
    };
    let ended = if host {
        crate::host::detach::host(handle, task, run_dir.as_deref()).await.map(|o| (o, false))
    } else {
        let rx = if l.step_lines { rx } else { tokio::sync::mpsc::channel(1).1 };
        front_end(handle, rx, task, l.settings, l.flags).await
    };
    if let Some(e) = endpoint {
        // Returns as soon as every client has its last lines; the bound is a stuck client's
        // write timeout and more (2 s once cut a loaded host's final snapshot off).
        e.finish(Duration::from_secs(6)).await;
    }
    let (outcome, signalled) = ended?;
    let s = snaps.borrow();
    Ok(Ended {
        outcome,
        manipulations: s.counters.manipulations,
        goals_reached: s.counters.goals_reached,
        signalled,
        session_s: s.elapsed_s,
        instrument_time: s.instrument_time,
        unrecorded: s.unrecorded,
    })
}

/// The in-process front-end (headless printer or TUI) until the session ends; true when a
/// signal ended the TUI.
async fn front_end(
    handle: crate::session::SessionHandle,
    rx: tokio::sync::mpsc::Receiver<StepRecord>,
    mut task: tokio::task::JoinHandle<Outcome>,
    settings: &Settings,
    flags: &SessionFlags,
) -> anyhow::Result<(Outcome, bool)> {
    if flags.headless {
        let format = if flags.json {
            crate::ui::headless::Format::Json
        } else {
            crate::ui::headless::Format::Text
        };
        crate::ui::headless::follow(handle, format, rx, abort_grace(settings)).await;
        return Ok((await_aborted(&mut task, settings).await?, false));
    }
    drop(rx);
    let commander = handle.commander();
    let reason = match crate::ui::run_tui(handle, settings).await {
        Ok(r) => r,
        Err(e) => {
            // The UI failed (its terminal unusable): the session must still end in the safe
            // state before the process does, or the run is left "crashed" mid-manipulation.
            tracing::error!("TUI failed: {e:#}; aborting the session");
            let _ = tokio::time::timeout(abort_grace(settings), commander.send(crate::session::Command::Abort)).await;
            let ended = await_aborted(&mut task, settings).await;
            return Err(match ended {
                Ok(_) => e,
                Err(why) => e.context(why),
            });
        }
    };
    tracing::info!("TUI ended: {reason:?}");
    // A hang-up is a signal too (SIGHUP; Windows' console closing): whatever then aborts the
    // session, the exit code says a signal did (130), not the user.
    let signalled = matches!(reason, crate::ui::ExitReason::Terminated | crate::ui::ExitReason::Hangup);
    if reason == crate::ui::ExitReason::Hangup && settings.ui.on_hangup == crate::config::settings::OnHangup::Continue {
        // The run goes on headless, journalled, to its end; a later signal still aborts it.
        tokio::select! {
            _ = crate::signals::termination() => { let _ = commander.send(crate::session::Command::Abort).await; }
            r = &mut task => return r.map(|o| (o, false)).map_err(|e| anyhow::anyhow!("session task: {e}")),
        }
    } else {
        let _ = commander.send(crate::session::Command::Abort).await;
    }
    Ok((await_aborted(&mut task, settings).await?, signalled))
}
