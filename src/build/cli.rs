//! `mamstm build STRUCTURE.toml`: image an overview, detect the blocks, plan, move block after
//! block on one session (one agent, learning throughout), re-plan after every move, report.

use super::director::{BuildDirector, BuildParams};
use super::report::BuildReport;
use super::resume::{self, BUILD_JOURNAL, STRUCTURE_COPY};
use super::scatter::{scatter_species, share};
use super::species;
use super::structure::Structure;
use crate::config::input::Input;
use crate::config::settings::{InstrumentKind, Settings};
use crate::image::ScanFrame;
use crate::launcher::{Launch, SessionFlags, launch, precheck};
use crate::session::journal::Journal;
use crate::session::run::{MoietyPlan, Outcome, SessionConfig};
use anyhow::{Context, bail};
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};

/// `mamstm build`.
#[derive(Debug, Clone, Args)]
pub struct BuildArgs {
    /// The structure (TOML: `sites_nm = [[x, y], …]`, see docs/build.md).
    #[arg(required_unless_present = "resume", conflicts_with = "resume")]
    pub structure: Option<PathBuf>,
    /// Continue the build in this run directory: its structure, plans, tables and seed.
    #[arg(long, value_name = "RUN_DIR")]
    pub resume: Option<PathBuf>,
    /// The flags `build` shares with `run`.
    #[command(flatten)]
    pub flags: SessionFlags,
    /// Simulator only: this many blocks at seeded random positions (default: sites + 1).
    #[arg(long, value_name = "N")]
    pub scatter: Option<usize>,
    /// Manipulations one move may take before it counts as failed.
    #[arg(long, value_name = "N", default_value_t = 400, value_parser = clap::value_parser!(u32).range(1..))]
    pub move_budget: u32,
    /// Failed moves in a row before a block is skipped.
    #[arg(long, value_name = "N", default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_fails: u32,
    /// Where to write the SVG of the final positions (default: build.svg in the run directory).
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
}

/// Margin of the overview around the structure, nm: room for the blocks and their detours.
const OVERVIEW_MARGIN_NM: f64 = 6.0;
/// Largest overview, pixels per side.
const MAX_OVERVIEW_PX: usize = 1024;

/// The overview frame around the structure, inside the safety area, at the pixel size of the
/// per-manipulation frames (so detection sees blocks the same way).
pub fn overview_frame(sites: &[(f64, f64)], settings: &Settings) -> ScanFrame {
    let [x0, y0, x1, y1] = settings.safety.area_nm;
    let (mut lo, mut hi) = ((f64::MAX, f64::MAX), (f64::MIN, f64::MIN));
    for s in sites {
        (lo.0, lo.1, hi.0, hi.1) = (lo.0.min(s.0), lo.1.min(s.1), hi.0.max(s.0), hi.1.max(s.1));
    }
    let side = ((hi.0 - lo.0).max(hi.1 - lo.1) + 2.0 * OVERVIEW_MARGIN_NM).min(x1 - x0).min(y1 - y0);
    let h = side / 2.0;
    let c = (((lo.0 + hi.0) / 2.0).clamp(x0 + h, x1 - h), ((lo.1 + hi.1) / 2.0).clamp(y0 + h, y1 - h));
    let im = &settings.imaging;
    let px_nm = im.frame_nm / im.pixels as f64;
    let pixels = ((side / px_nm).ceil() as usize).clamp(64, MAX_OVERVIEW_PX);
    ScanFrame::square(c, side, pixels)
}

/// [x0, y0, x1, y1] of a frame, shrunk by `inset` nm.
fn inner(f: &ScanFrame, inset: f64) -> [f64; 4] {
    let (cx, cy) = f.centre_nm;
    let h = f.size_nm.0.min(f.size_nm.1) / 2.0 - inset;
    [cx - h, cy - h, cx + h, cy + h]
}

/// Fails unless every site lies inside the safety area.
fn check_sites(structure: &Structure, sites: &[(f64, f64)], settings: &Settings) -> anyhow::Result<()> {
    let [x0, y0, x1, y1] = settings.safety.area_nm;
    if let Some(i) = sites.iter().position(|s| s.0 < x0 || s.0 > x1 || s.1 < y0 || s.1 > y1) {
        bail!(
            "sites_nm[{i}] = [{}, {}] lies at ({:.2}, {:.2}) nm, outside safety.area_nm {:?}; allowed: sites inside the area",
            structure.sites_nm[i].0,
            structure.sites_nm[i].1,
            sites[i].0,
            sites[i].1,
            settings.safety.area_nm
        );
    }
    Ok(())
}

/// Blocks for the simulator: scattered over the overview, off the sites and the reference, each
/// with its species (by default one more block per species than it has sites).
fn scattered(
    args: &BuildArgs,
    structure: &Structure,
    sites: &[(f64, f64)],
    frame: &ScanFrame,
    radius: f64,
    seed: u64,
) -> anyhow::Result<Vec<((f64, f64), usize)>> {
    let counts = share(&structure.sites_per_species(), args.scatter).map_err(anyhow::Error::msg)?;
    let avoid: Vec<(f64, f64)> = sites.iter().copied().chain(structure.reference_nm).collect();
    let apart = structure.clearance_nm + radius;
    scatter_species(&counts, inner(frame, 2.0), &avoid, apart, seed).map_err(anyhow::Error::msg)
}

/// Simulated blocks as the launcher takes them: plans (positions) and their species.
fn sim_blocks(blocks: Vec<((f64, f64), usize)>) -> (Vec<MoietyPlan>, Vec<usize>) {
    blocks
        .into_iter()
        .map(|(p, k)| {
            let plan = MoietyPlan {
                position_nm: p,
                goals: vec![],
            };
            (plan, k)
        })
        .unzip()
}

/// A build ready to start: its files, session, journal, director and simulated blocks.
struct Opened {
    input: Input,
    settings: Settings,
    cfg: SessionConfig,
    journal: Journal,
    dir: PathBuf,
    frame: ScanFrame,
    director: BuildDirector,
    report: Arc<Mutex<BuildReport>>,
    blocks: Vec<MoietyPlan>,
    /// The species of each of `blocks`.
    block_species: Vec<usize>,
    /// The build's time before this process (a resumed build), s.
    time_before_s: f64,
}

/// How the moves are run, from the flags and the overview.
fn params(args: &BuildArgs, radius_nm: f64, frame: ScanFrame) -> BuildParams {
    BuildParams {
        radius_nm,
        overview: frame,
        bounds: inner(&frame, 1.0),
        move_budget: args.move_budget,
        max_fails: args.max_fails,
    }
}

/// The simulator puts the structure's reference adsorbate where it was last seen.
fn sim_reference(settings: &mut Settings, at: Option<(f64, f64)>) {
    let sim = &mut settings.instrument.sim;
    if let Some(r) = at.filter(|_| sim.references_nm.is_empty() && settings.instrument.kind == InstrumentKind::Sim) {
        sim.references_nm.push([r.0, r.1]);
    }
}

/// A new build: a new run directory with the structure's copy.
fn open_new(args: &BuildArgs, path: &std::path::Path) -> anyhow::Result<Opened> {
    let f = &args.flags;
    let (mut run_input, mut settings) = crate::config::load(&f.common)?;
    precheck(f, &settings)?;
    f.apply(&mut settings);
    f.apply_agent(&mut run_input)?;
    let structure = Structure::load(path)?;
    let sp = species::load(&structure.species_names, &structure.inputs, &run_input, &settings, &|i| f.apply_agent(i))?;
    if sp.mixed() && f.load_q.is_some() {
        bail!(
            "--load-q: one table for {} species: allowed only for a build of one species",
            sp.inputs.len()
        );
    }
    let input = sp.inputs[0].clone();
    let sites = structure.lab_sites(None);
    check_sites(&structure, &sites, &settings)?;
    let radius = input.raw.goal.radius_nm;
    let frame = overview_frame(&sites, &settings);
    // The session of a build: no moieties of its own (the director gives them), one lap.
    let mut cfg = f.session_config(&input, &settings, f.interactive())?;
    cfg.species = sp.inputs[1..].to_vec();
    let blocks = match settings.instrument.kind {
        InstrumentKind::Sim => scattered(args, &structure, &sites, &frame, radius, cfg.seed)?,
        _ if args.scatter.is_some() => bail!("--scatter places blocks on the simulator only (instrument.kind = \"sim\")"),
        _ => vec![],
    };
    let (blocks, block_species) = sim_blocks(blocks);
    sim_reference(&mut settings, structure.reference_nm);
    cfg.settings = settings.clone();
    let journal = Journal::create(std::path::Path::new(&settings.journal.runs_dir), &cfg).map_err(anyhow::Error::msg)?;
    let dir = journal.dir().path.clone();
    cfg.run_dir = Some(dir.clone());
    eprintln!("run directory: {}", dir.display());
    std::fs::copy(path, dir.join(STRUCTURE_COPY)).with_context(|| format!("copy the structure into {}", dir.display()))?;
    let (director, report) = BuildDirector::new(structure, params(args, radius, frame), Some(dir.join(BUILD_JOURNAL))).map_err(anyhow::Error::msg)?;
    Ok(Opened {
        input,
        settings,
        cfg,
        journal,
        dir,
        frame,
        director,
        report,
        blocks,
        block_species,
        time_before_s: 0.0,
    })
}

/// A build continued in its run directory: the structure's copy, build.jsonl, and the session's
/// tables and counters; on the simulator the surface is rebuilt from the last overview.
fn open_resumed(args: &BuildArgs, path: &std::path::Path) -> anyhow::Result<Opened> {
    let f = &args.flags;
    let plan_flags = [
        ("--seed", f.seed.is_some()),
        ("--load-q", f.load_q.is_some()),
        ("--scatter", args.scatter.is_some()),
        ("--agent", f.agent.is_some()),
    ];
    if let Some((flag, _)) = plan_flags.iter().find(|p| p.1) {
        bail!("{flag} cannot be combined with --resume: the build continues with its own blocks, tables, agent and seed");
    }
    let r = crate::session::resume::prepare(path, &f.common.input, &f.common.config)?;
    let mut settings = r.settings;
    precheck(f, &settings)?;
    let prev = resume::read(&r.dir.file(BUILD_JOURNAL)).map_err(anyhow::Error::msg)?;
    // Read before the journal reopens (which starts a new segment's status).
    let last_activity = crate::session::journal::status::read(&r.dir).ok().flatten().map(|s| s.last_activity_s);
    let time_before_s = prev.time_before_s(last_activity);
    let structure = Structure::load(&r.dir.file(STRUCTURE_COPY))?;
    let sites = structure.lab_sites(None);
    check_sites(&structure, &sites, &settings)?;
    let frame = overview_frame(&sites, &settings);
    let total = r.state.manipulations;
    let last_seen = r.moieties.first().map(|m| m.position_nm);
    let surface = resume::surface(&prev, total > prev.manipulations(), last_seen);
    let (blocks, block_species) = sim_blocks(surface.into_iter().zip(prev.block_species.iter().copied()).collect());
    if structure.species_names.len().max(1) != 1 + r.species.len() {
        bail!(
            "{}: the structure has {} species but the run directory holds {} species inputs (input.json, input-s<k>.json)",
            r.dir.file(STRUCTURE_COPY).display(),
            structure.species_names.len(),
            1 + r.species.len()
        );
    }
    sim_reference(&mut settings, prev.reference.or(structure.reference_nm));
    let mut cfg = f.session_config(&r.input, &settings, f.interactive())?;
    (cfg.seed, cfg.resume, cfg.species) = (r.seed, Some(r.state), r.species);
    eprintln!(
        "resuming build {}: {total} manipulations, {} plans, {} of {} sites filled at the last one",
        r.dir.path.display(),
        prev.plans,
        prev.filled.len(),
        sites.len()
    );
    let journal = Journal::reopen(r.dir, &cfg).map_err(anyhow::Error::msg)?;
    let dir = journal.dir().path.clone();
    cfg.run_dir = Some(dir.clone());
    let p = params(args, r.input.raw.goal.radius_nm, frame);
    let (director, report) = BuildDirector::resume(structure, p, dir.join(BUILD_JOURNAL), &prev, total, time_before_s).map_err(anyhow::Error::msg)?;
    Ok(Opened {
        input: r.input,
        settings,
        cfg,
        journal,
        dir,
        frame,
        director,
        report,
        blocks,
        block_species,
        time_before_s,
    })
}

/// Runs `mamstm build`; exit 0 when every site is filled within the goal radius, 3 when the
/// build stopped short, 130 aborted, 1 on an error.
pub fn run(args: &BuildArgs) -> anyhow::Result<ExitCode> {
    let f = &args.flags;
    if f.detach {
        return crate::host::detach::spawn();
    }
    f.check_terminal("build STRUCTURE")?;
    let o = match (&args.resume, &args.structure) {
        (Some(dir), _) => open_resumed(args, dir)?,
        (None, Some(path)) => open_new(args, path)?,
        (None, None) => bail!("a STRUCTURE file or --resume RUN_DIR is needed"),
    };
    f.init_log(&o.settings, Some(&o.dir))?;
    let started = std::time::Instant::now();
    let ended = launch(Launch {
        input: &o.input,
        settings: &o.settings,
        cfg: o.cfg,
        journal: o.journal,
        flags: f,
        director: Some(Box::new(o.director)),
        sim_moieties: o.blocks,
        sim_species: o.block_species,
        // Progress lines only: the per-manipulation lines are in the run's journal.
        step_lines: false,
    })?;
    let mut r = o.report.lock().unwrap_or_else(|p| p.into_inner()).clone();
    finish_report(
        &mut r,
        &ended.outcome,
        ended.manipulations,
        o.time_before_s + started.elapsed().as_secs_f64(),
    );
    write_outputs(args, &r, &o.frame, &o.dir)?;
    Ok(match ended.outcome {
        Outcome::Finished | Outcome::StepLimit if r.complete => ExitCode::SUCCESS,
        Outcome::Finished | Outcome::StepLimit => ExitCode::from(3),
        Outcome::Aborted if f.interactive() && !ended.signalled => ExitCode::from(3),
        Outcome::Aborted => ExitCode::from(130),
        Outcome::Failed(_) => ExitCode::from(1),
    })
}

/// Totals from the session, and why it stopped if the director did not say.
fn finish_report(r: &mut BuildReport, outcome: &Outcome, manipulations: u64, time_s: f64) {
    r.manipulations = manipulations;
    r.time_s = time_s;
    if r.stopped.is_none() && !r.complete {
        r.stopped = Some(match outcome {
            Outcome::Finished => "stopped short".into(),
            Outcome::StepLimit => "the manipulation limit was reached".into(),
            Outcome::Aborted => "aborted".into(),
            Outcome::Failed(e) => e.clone(),
        });
    }
}

/// The report on stdout (text, or the `{"build": …}` line), the SVG and build-report.json.
fn write_outputs(args: &BuildArgs, r: &BuildReport, frame: &ScanFrame, dir: &std::path::Path) -> anyhow::Result<()> {
    let svg_path = args.svg.clone().unwrap_or_else(|| dir.join("build.svg"));
    std::fs::write(&svg_path, r.svg(inner(frame, 0.0))).with_context(|| format!("write {}", svg_path.display()))?;
    let json = r.json();
    std::fs::write(dir.join("build-report.json"), format!("{json}\n")).with_context(|| format!("write {}/build-report.json", dir.display()))?;
    if args.flags.json {
        println!("{json}");
    } else {
        print!("{}", r.text());
        println!("SVG of the final positions: {}", svg_path.display());
    }
    Ok(())
}
