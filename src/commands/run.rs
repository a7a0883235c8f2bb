//! `mamstm run`: builds the instrument, the session and the front-end from the command line.

use crate::commands::launcher::{SessionFlags, precheck};
use crate::config::input::Input;
use crate::config::settings::{InstrumentKind, Settings};
use crate::session::goals_file::{Goals, load_goals, square_goals};
use crate::session::journal::Journal;
use crate::session::journal::layout::RunDir;
use crate::session::run::{Locate, MoietyPlan, Outcome, SessionConfig};
use crate::vision::overview::overview_adsorbates;
use anyhow::bail;
use clap::Args;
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
    let (mut input, mut settings) = args.flags.common.load()?;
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
fn end_summary(ended: &crate::commands::launcher::Ended, dir: &std::path::Path) -> String {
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
    let ended = crate::commands::launcher::launch(crate::commands::launcher::Launch {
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
