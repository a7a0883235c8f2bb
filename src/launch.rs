//! `mamstm run`: builds the instrument, the session and the front-end from the command line.

use crate::config::input::Input;
use crate::config::settings::{InstrumentKind, Settings};
use crate::config::{ConfigError, parse_toml, read_file};
use crate::launcher::{SessionFlags, precheck};
use crate::session::journal::Journal;
use crate::session::journal::layout::RunDir;
use crate::session::run::{Locate, MoietyPlan, Outcome, ReferencePlan, SessionConfig};
use anyhow::{Context, bail};
use clap::Args;
use serde::Deserialize;
use std::path::PathBuf;

/// `mamstm run`.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// The flags `run` shares with `build`.
    #[command(flatten)]
    pub flags: SessionFlags,
    /// Laps of the goal list; 0 = until stopped. Default: a `--goals` file runs once; the
    /// demonstration's 10 nm square laps until stopped in the TUI, once headless.
    #[arg(long, value_name = "N")]
    pub laps: Option<u32>,
    /// Goals (TOML: `goals_nm = [[x, y], …]`, or `[[moiety]]` tables with `position_nm` and `goals_nm`).
    #[arg(long, value_name = "FILE")]
    pub goals: Option<PathBuf>,
    /// Continue the run in this directory: its last checkpoint plus its journal (see docs/journal.md).
    #[arg(long, value_name = "RUN_DIR")]
    pub resume: Option<PathBuf>,
    /// An overview scan (.sxm or .dat): its adsorbates are shown on the map as building blocks.
    #[arg(long, value_name = "FILE")]
    pub overview: Option<PathBuf>,
}

/// The adsorbates of an overview scan, lab nm (instrument coordinates of the scan frame), found
/// with the session's detector settings.
pub fn overview_adsorbates(path: &std::path::Path, params: &crate::vision::DetectParams) -> anyhow::Result<Vec<(f64, f64)>> {
    let scan = crate::formats::read(path)?;
    let ch = scan.channel(None, crate::formats::Direction::Forward).with_context(|| {
        format!(
            "{}: no topography channel (channels: {})",
            path.display(),
            scan.channel_names().join(", ")
        )
    })?;
    let found = crate::vision::detect_all(&ch.image, params);
    Ok(found.iter().map(|d| (d.x_nm, d.y_nm)).collect())
}

/// One moiety of a goals file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GoalsMoiety {
    position_nm: [f64; 2],
    goals_nm: Vec<[f64; 2]>,
}

/// A goals file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GoalsFile {
    #[serde(default)]
    goals_nm: Vec<[f64; 2]>,
    #[serde(default)]
    moiety: Vec<GoalsMoiety>,
    /// A fixed adsorbate the goals are anchored to (drift correction).
    reference_nm: Option<[f64; 2]>,
    /// Re-detect the reference every this many manipulations.
    reference_every: Option<u32>,
}

/// The paper's demonstration trajectory: a 10 nm square from the origin, back to the start.
pub fn square_goals() -> Vec<(f64, f64)> {
    vec![(10.0, 0.0), (10.0, 10.0), (0.0, 10.0), (0.0, 0.0)]
}

/// What a goals file asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct Goals {
    /// The moieties with their goals.
    pub moieties: Vec<MoietyPlan>,
    /// The adsorbate the goals are anchored to.
    pub reference: Option<ReferencePlan>,
    /// The first moiety's position is assumed (plain `goals_nm`, no `position_nm`).
    pub assumed_start: bool,
}

/// Reads a goals file into moiety plans (default start at the origin) and an optional reference.
pub fn load_goals(path: &std::path::Path) -> Result<Goals, ConfigError> {
    let f: GoalsFile = parse_toml(&read_file(path)?).map_err(|e| e.in_file(path))?;
    let to = |v: &[[f64; 2]]| v.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>();
    let mut plans: Vec<MoietyPlan> = f
        .moiety
        .iter()
        .map(|m| MoietyPlan {
            position_nm: (m.position_nm[0], m.position_nm[1]),
            goals: to(&m.goals_nm),
        })
        .collect();
    if !f.goals_nm.is_empty() {
        plans.insert(
            0,
            MoietyPlan {
                position_nm: (0.0, 0.0),
                goals: to(&f.goals_nm),
            },
        );
    }
    if plans.is_empty() || plans.iter().any(|p| p.goals.is_empty()) {
        return Err(ConfigError::message("goals_nm", "at least one goal [x, y] for each moiety").in_file(path));
    }
    let every = f.reference_every.unwrap_or(10);
    if every == 0 {
        return Err(ConfigError::field("reference_every", 0, ">= 1").in_file(path));
    }
    let reference = f.reference_nm.map(|p| ReferencePlan {
        position_nm: (p[0], p[1]),
        every,
    });
    Ok(Goals {
        moieties: plans,
        reference,
        assumed_start: !f.goals_nm.is_empty(),
    })
}

/// Builds the session configuration from the arguments.
pub fn session_config(args: &RunArgs, input: &Input, settings: &Settings, tui: bool) -> anyhow::Result<SessionConfig> {
    let goals = match &args.goals {
        Some(p) => load_goals(p)?,
        None => Goals {
            moieties: vec![MoietyPlan {
                position_nm: (0.0, 0.0),
                goals: square_goals(),
            }],
            reference: None,
            assumed_start: true,
        },
    };
    let Goals {
        moieties,
        reference,
        assumed_start,
    } = goals;
    if let Some(p) = &args.goals {
        crate::session::plan::check_in_area(&moieties, reference.as_ref(), settings.safety.area_nm)
            .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    }
    // A goals file is a task: once. The demonstration square is a show: it laps in the TUI.
    let laps = args.laps.unwrap_or(if tui && args.goals.is_none() { 0 } else { 1 });
    let mut cfg = args.flags.session_config(input, settings, tui)?;
    (cfg.moieties, cfg.reference, cfg.cyclic, cfg.laps) = (moieties, reference, laps == 0, laps);
    // On a real instrument nobody knows where an assumed start is: find it in the current frame.
    if assumed_start && settings.instrument.kind != InstrumentKind::Sim {
        cfg.locate = Locate::InFrame;
    }
    if let Some(p) = &args.overview {
        cfg.adsorbates = overview_adsorbates(p, &crate::vision::DetectParams::for_input(&input.raw.moiety))?;
    }
    Ok(cfg)
}

/// The session of a resumed run: the plan, seed and tables come from the run directory, so flags
/// that would change them are refused.
fn resumed(args: &RunArgs, dir: &std::path::Path, tui: bool) -> anyhow::Result<(Input, Settings, SessionConfig, RunDir)> {
    let plan_flags = [
        ("--goals", args.goals.is_some()),
        ("--load-q", args.flags.load_q.is_some()),
        ("--laps", args.laps.is_some()),
        ("--seed", args.flags.seed.is_some()),
        ("--agent", args.flags.agent.is_some()),
    ];
    if let Some((flag, _)) = plan_flags.iter().find(|f| f.1) {
        bail!("{flag} cannot be combined with --resume: the run continues with its own plan.json, tables, agent and seed");
    }
    if dir.join(crate::session::journal::layout::BUILD_JOURNAL).exists() {
        bail!("{} is a build: continue it with `mamstm build --resume {}`", dir.display(), dir.display());
    }
    let r = crate::session::resume::prepare(dir, &args.flags.common.input, &args.flags.common.config)?;
    let mut cfg = session_config(args, &r.input, &r.settings, tui)?;
    cfg.moieties = r.moieties;
    (cfg.cyclic, cfg.laps, cfg.seed, cfg.locate) = (r.cyclic, r.laps, r.seed, r.locate);
    cfg.load_q.clear();
    cfg.resume = Some(r.state);
    Ok((r.input, r.settings, cfg, r.dir))
}

// journal: the run directory (new, or the one resumed) is opened before the instrument is touched.
/// Loads the files and opens the run's journal: a new run directory, or the one `--resume` names.
fn open_run(args: &RunArgs, tui: bool) -> anyhow::Result<(Input, Settings, SessionConfig, Journal)> {
    if let Some(dir) = &args.resume {
        let (input, settings, mut cfg, run) = resumed(args, dir, tui)?;
        precheck(&args.flags, &settings)?;
        let r = cfg.resume.as_ref().expect("resumed sets it");
        crate::util::note_line(&format!(
            "resuming {}: {} manipulations, {} goals reached, {} records replayed after the checkpoint",
            run.path.display(),
            r.manipulations,
            r.goals_reached,
            r.replayed
        ));
        r.notes.iter().for_each(|n| crate::util::note_line(&format!("resume: {n}")));
        let journal = Journal::reopen(run, &cfg).map_err(anyhow::Error::msg)?;
        cfg.run_dir = Some(journal.dir().path.clone());
        return Ok((input, settings, cfg, journal));
    }
    let (mut input, mut settings) = crate::config::load(&args.flags.common)?;
    precheck(&args.flags, &settings)?;
    refuse_demonstration(args, &settings)?;
    args.flags.apply(&mut settings);
    args.flags.apply_agent(&mut input)?;
    let mut cfg = session_config(args, &input, &settings, tui)?;
    let journal = Journal::create(std::path::Path::new(&settings.journal.runs_dir), &cfg).map_err(anyhow::Error::msg)?;
    cfg.run_dir = Some(journal.dir().path.clone());
    crate::util::note_line(&format!("run directory: {}", journal.dir().path.display()));
    Ok((input, settings, cfg, journal))
}

/// The demonstration square is for the simulator: on a real instrument it would drive a molecule
/// nobody located along goals nobody chose.
fn refuse_demonstration(args: &RunArgs, settings: &Settings) -> anyhow::Result<()> {
    let kind = settings.instrument.kind;
    if args.goals.is_none() && kind != InstrumentKind::Sim {
        bail!(
            "no --goals: the demonstration square runs on the simulator only (instrument.kind = \"{}\"). \
             Give the goals in the controller's nm: --goals FILE with goals_nm = [[x, y], …] \
             (the moiety is then located in the controller's current scan frame) or [[moiety]] tables \
             with position_nm and goals_nm (README, \"A session on a real instrument\")",
            kind.name()
        );
    }
    Ok(())
}

/// What a user who quit the TUI needs: how the run ended, its counts, and how to go on.
fn end_summary(ended: &crate::launcher::Ended, dir: &std::path::Path) -> String {
    let how = match &ended.outcome {
        Outcome::Finished => "finished".to_string(),
        Outcome::StepLimit => "stopped at the manipulation limit".to_string(),
        Outcome::Aborted => "aborted".to_string(),
        Outcome::Failed(e) => format!("failed ({e})"),
    };
    let mut line = format!(
        "run {}: {how} after {} manipulations, {} goals reached, {:.0} s",
        dir.display(),
        ended.manipulations,
        ended.goals_reached,
        ended.session_s
    );
    if ended.outcome != Outcome::Finished {
        line.push_str(&format!("; continue with: {}", crate::session::journal::layout::resume_command(dir)));
    }
    line
}

/// Runs `mamstm run`; the exit code tells how it ended (0 all goals reached or the user quit).
pub fn run(args: &RunArgs) -> anyhow::Result<std::process::ExitCode> {
    let f = &args.flags;
    if f.detach {
        return crate::host::detach::spawn();
    }
    // From here a signal aborts the session once it runs, never a half-made run directory.
    crate::signals::catch_early();
    // A detached run is a TUI run without its terminal: someone can attach to answer it.
    f.check_terminal("run")?;
    let interactive = f.interactive();
    let (input, settings, cfg, journal) = open_run(args, interactive)?;
    f.init_log(&settings, cfg.run_dir.as_deref())?;
    let run_dir = cfg.run_dir.clone();
    let sim_moieties = cfg.moieties.clone();
    let ended = crate::launcher::launch(crate::launcher::Launch {
        input: &input,
        settings: &settings,
        cfg,
        journal,
        flags: f,
        director: None,
        sim_moieties,
        sim_species: vec![],
        step_lines: true,
    })?;
    if interactive
        && !f.host
        && let Some(dir) = &run_dir
    {
        crate::util::note_line(&end_summary(&ended, dir));
    }
    Ok(match ended.outcome {
        Outcome::Finished => std::process::ExitCode::SUCCESS,
        Outcome::StepLimit => std::process::ExitCode::from(3),
        // A user's abort in the TUI is a normal end; a signal's is 130, as headless.
        Outcome::Aborted if interactive && !ended.signalled => std::process::ExitCode::SUCCESS,
        Outcome::Aborted => std::process::ExitCode::from(130),
        Outcome::Failed(_) => std::process::ExitCode::from(1),
    })
}
