//! `mamstm build STRUCTURE.toml`: image an overview, detect the blocks, plan, move block after
//! block on one session (one agent, learning throughout), re-plan after every move, report.

use crate::assembly::director::{BuildDirector, BuildParams};
use crate::assembly::overview::{inner, overview_frame};
use crate::assembly::report::BuildReport;
use crate::assembly::resume::{self, STRUCTURE_COPY};
use crate::assembly::scatter::{scatter_species, share};
use crate::assembly::species;
use crate::assembly::structure::Structure;
use crate::commands::launcher::{Launch, SessionFlags, launch, precheck};
use crate::config::input::Input;
use crate::config::settings::{InstrumentKind, Settings};
use crate::image::ScanFrame;
use crate::session::journal::Journal;
use crate::session::journal::layout::BUILD_JOURNAL;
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

/// Fails unless every site lies inside the safety area.
/// Every site and the reference lie inside `safety.area_nm` by `margin` (the tip's reach around
/// a block: the action space's largest offset, at least 1 nm), so no move needs the tip outside.
fn check_sites(path: &std::path::Path, structure: &Structure, sites: &[(f64, f64)], settings: &Settings, margin: f64) -> anyhow::Result<()> {
    let area = settings.safety.area_nm;
    let [x0, y0, x1, y1] = area;
    let inside = |p: &(f64, f64)| p.0 >= x0 + margin && p.0 <= x1 - margin && p.1 >= y0 + margin && p.1 <= y1 - margin;
    let allowed = format!("allowed: at least {margin:.2} nm inside safety.area_nm {area:?} (the tip's reach around a block)");
    if let Some(r) = structure.reference_nm.filter(|r| !inside(r)) {
        bail!("{}: reference_nm = [{}, {}]: {allowed}", path.display(), r.0, r.1);
    }
    if let Some(i) = sites.iter().position(|s| !inside(s)) {
        let (w, at) = (structure.sites_nm[i], sites[i]);
        bail!(
            "{}: sites_nm[{i}] = [{}, {}] lies at ({:.2}, {:.2}) nm; {allowed}",
            path.display(),
            w.0,
            w.1,
            at.0,
            at.1
        );
    }
    Ok(())
}

/// The least clearance a species' input allows, nm, and why: its keep-out radius (closer, a
/// block on its site would be inside its neighbour's keep-out); in lateral mode also the drag's
/// start behind the block, offset_factor × max(l, w) (a neighbour closer to a site than that is
/// in the way of every drag that comes in from its side). At least 1 nm (touching moieties).
fn least_clearance(input: &Input) -> (f64, String) {
    let m = &input.raw.moiety;
    let mut least = (m.keep_out(), format!("its moiety.keep_out_nm, {:.2} nm", m.keep_out()));
    if input.raw.mode == crate::config::input::Mode::Lateral {
        let start = m.length_nm.max(m.width_nm) * input.raw.lateral.offset_factor;
        if start > least.0 {
            least = (
                start,
                format!("a drag starts lateral.offset_factor × max(l, w) = {start:.2} nm behind its block"),
            );
        }
    }
    if least.0 < 1.0 {
        least = (1.0, "closer than 1 nm two moieties touch".into());
    }
    least
}

/// The structure's clearance against each species' least ([`least_clearance`]).
fn check_clearance(path: &std::path::Path, structure: &Structure, inputs: &[Input]) -> anyhow::Result<()> {
    for (k, input) in inputs.iter().enumerate() {
        let (least, why) = least_clearance(input);
        if structure.clearance_nm < least - 1e-9 {
            let whose = match structure.species_names.get(k) {
                Some(n) if inputs.len() > 1 => format!("species {n} in {} mode", input.raw.mode.name()),
                _ => format!("{} mode", input.raw.mode.name()),
            };
            bail!(
                "{}: clearance_nm = {}: allowed: at least {least:.2} nm for {whose} ({why}) … 10 nm",
                path.display(),
                structure.clearance_nm
            );
        }
    }
    Ok(())
}

/// Goals reached as events.jsonl records them (`"kind":"goal_reached"` lines).
fn goals_in_events(path: &std::path::Path) -> u64 {
    let text = crate::util::read_text(path).unwrap_or_default();
    text.lines().filter(|l| l.contains("\"kind\":\"goal_reached\"")).count() as u64
}

/// The run directory's structure.toml must still be the structure the build started with
/// (build.jsonl's first line): an edited copy would change the build under the plans made.
fn check_copy(copy: &std::path::Path, now: &Structure, started: Option<&serde_json::Value>) -> anyhow::Result<()> {
    let Some(started) = started else { return Ok(()) };
    let now = now.journalled();
    for key in ["sites_nm", "reference_nm", "species", "clearance_nm", "order"] {
        if now[key] != started[key] {
            bail!(
                "{}: {key} = {} differs from the structure the build started with ({} in build.jsonl line 1); allowed: the copy as it was",
                copy.display(),
                now[key],
                started[key]
            );
        }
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
    scatter_species(&counts, inner(frame, 2.0), &avoid, apart, seed).map_err(|e| match args.scatter {
        Some(n) => anyhow::anyhow!("--scatter {n}: {e}"),
        None => anyhow::anyhow!("the default scatter (one more block than sites of each species): {e}"),
    })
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
    director: BuildDirector,
    report: Arc<Mutex<BuildReport>>,
    blocks: Vec<MoietyPlan>,
    /// The species of each of `blocks`.
    block_species: Vec<usize>,
    /// The build's time before this process (a resumed build), s.
    time_before_s: f64,
    /// The build's instrument time before this process (a resumed build): all, and in no record.
    instrument_before: (crate::instrument::ledger::InstrumentTime, f64),
}

/// How the moves are run, from the flags and the overview.
fn params(args: &BuildArgs, radius_nm: f64, frame: ScanFrame, keep_out_nm: Vec<f64>) -> BuildParams {
    BuildParams {
        radius_nm,
        keep_out_nm,
        overview: frame,
        bounds: inner(&frame, 1.0),
        move_budget: args.move_budget,
        max_fails: args.max_fails,
    }
}

/// Each species' keep-out radius, nm.
fn keep_outs(inputs: &[Input]) -> Vec<f64> {
    inputs.iter().map(|i| i.raw.moiety.keep_out()).collect()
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
    let (mut run_input, mut settings) = f.common.load()?;
    precheck(f, &settings)?;
    f.apply(&mut settings);
    f.apply_agent(&mut run_input)?;
    let structure = Structure::load(path)?;
    let sp = species::load(&structure.species_names, &structure.inputs, &run_input, &settings, &|i| f.apply_agent(i))
        .with_context(|| path.display().to_string())?;
    if sp.mixed() && f.load_q.is_some() {
        bail!(
            "--load-q: one table for {} species: allowed only for a build of one species",
            sp.inputs.len()
        );
    }
    let input = sp.inputs[0].clone();
    let sites = structure.lab_sites(None);
    let reach = sp.inputs.iter().map(Input::a_max_nm).fold(1.0, f64::max);
    check_sites(path, &structure, &sites, &settings, reach)?;
    check_clearance(path, &structure, &sp.inputs)?;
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
    let text = crate::util::read_text(path).with_context(|| format!("read {}", path.display()))?;
    crate::util::atomic_write(&dir.join(STRUCTURE_COPY), text.as_bytes()).with_context(|| format!("copy the structure into {}", dir.display()))?;
    let (mut director, report) = BuildDirector::new(
        structure,
        params(args, radius, frame, keep_outs(&sp.inputs)),
        Some(dir.join(BUILD_JOURNAL)),
    )
    .map_err(anyhow::Error::msg)?;
    if settings.instrument.kind == InstrumentKind::Sim {
        // The simulated surface, so a build cut off before its first plan resumes on it.
        let at: Vec<(f64, f64)> = blocks.iter().map(|b| b.position_nm).collect();
        let line = serde_json::json!({"scatter": {"blocks_nm": at, "species": block_species}});
        director.record(line).map_err(anyhow::Error::msg)?;
    }
    Ok(Opened {
        input,
        settings,
        cfg,
        journal,
        dir,
        director,
        report,
        blocks,
        block_species,
        time_before_s: 0.0,
        instrument_before: Default::default(),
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
    let mut r = crate::session::resume::prepare(path, &f.common.input, &f.common.config)?;
    let mut settings = r.settings;
    precheck(f, &settings)?;
    let prev = resume::read(&r.dir.file(BUILD_JOURNAL)).map_err(anyhow::Error::msg)?;
    if prev.torn_bytes > 0 {
        r.state.notes.push(format!(
            "{BUILD_JOURNAL}: dropped a torn last line ({} bytes, cut off mid-write when the process died)",
            prev.torn_bytes
        ));
    }
    // Read before the journal reopens (which starts a new segment's status).
    let status = crate::session::journal::status::read(&r.dir).ok().flatten();
    let last_activity = status.as_ref().map(|s| s.last_activity_s);
    // The session counts goals against the last move's goal list only; every move's site and
    // waypoints reached so far are in the status the journal kept.
    // Without status.json, events.jsonl still has every goal reached.
    let kept = status.map_or_else(
        || goals_in_events(&r.dir.file(crate::session::journal::layout::EVENTS)),
        |s| s.goals_reached,
    );
    r.state.goals_reached = r.state.goals_reached.max(kept);
    let time_before_s = prev.time_before_s(last_activity);
    // The run directory's copy: never read through a link planted at its name.
    let copy = r
        .dir
        .member(STRUCTURE_COPY)
        .map_err(|e| anyhow::anyhow!("{}: {e}", r.dir.file(STRUCTURE_COPY).display()))?;
    let structure = Structure::load(&copy)?;
    check_copy(&copy, &structure, prev.structure.as_ref())?;
    let sites = structure.lab_sites(None);
    check_sites(&copy, &structure, &sites, &settings, r.input.a_max_nm().max(1.0))?;
    let frame = overview_frame(&sites, &settings);
    let total = r.state.manipulations;
    let last_seen = r.moieties.first().map(|m| m.position_nm);
    let surface: Vec<((f64, f64), usize)> = if prev.plans == 0 {
        // Cut off before its first plan: the surface as scattered at the start.
        prev.scattered.clone()
    } else {
        let s = resume::surface(&prev, total > prev.manipulations(), last_seen);
        s.into_iter().zip(prev.block_species.iter().copied()).collect()
    };
    if settings.instrument.kind == InstrumentKind::Sim {
        let apart = structure.clearance_nm + r.input.raw.goal.radius_nm;
        crate::assembly::scatter::check_count(surface.len(), inner(&frame, 2.0), apart)
            .map_err(|e| anyhow::anyhow!("{}: {e}", r.dir.file(BUILD_JOURNAL).display()))?;
    }
    let (blocks, block_species) = sim_blocks(surface);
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
        crate::util::printable(&r.dir.path.display().to_string()),
        prev.plans,
        prev.filled.len(),
        sites.len()
    );
    if let Some(state) = &cfg.resume {
        state.notes.iter().for_each(|n| crate::util::note_line(&format!("resume: {n}")));
    }
    let journal = Journal::reopen(r.dir, &cfg).map_err(anyhow::Error::msg)?;
    let dir = journal.dir().path.clone();
    cfg.run_dir = Some(dir.clone());
    let inputs: Vec<Input> = std::iter::once(r.input.clone()).chain(cfg.species.iter().cloned()).collect();
    let p = params(args, r.input.raw.goal.radius_nm, frame, keep_outs(&inputs));
    let before = crate::session::journal::status::read(journal.dir()).ok().flatten();
    let instrument_before = before.map_or_else(Default::default, |s| (s.instrument_total(), s.unrecorded.instrument_s));
    let (director, report) = BuildDirector::resume(structure, p, dir.join(BUILD_JOURNAL), &prev, total, time_before_s).map_err(anyhow::Error::msg)?;
    Ok(Opened {
        input: r.input,
        settings,
        cfg,
        journal,
        dir,
        director,
        report,
        blocks,
        block_species,
        time_before_s,
        instrument_before,
    })
}

/// Runs `mamstm build`; exit 0 when every site is filled within the goal radius, 3 when the
/// build stopped short, 130 aborted, 1 on an error.
pub fn run(args: &BuildArgs) -> anyhow::Result<ExitCode> {
    let f = &args.flags;
    check_svg_path(args.svg.as_deref(), &protected_files(args))?;
    if f.detach {
        return crate::host::detach::spawn();
    }
    // From here a signal aborts the session once it runs, never a half-made run directory.
    crate::signals::catch_early();
    f.check_terminal("build STRUCTURE")?;
    let o = match (&args.resume, &args.structure) {
        (Some(dir), _) => open_resumed(args, dir)?,
        (None, Some(path)) => open_new(args, path)?,
        (None, None) => bail!("a STRUCTURE file or --resume RUN_DIR is needed"),
    };
    f.init_log(&o.settings, Some(&o.dir))?;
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
    finish_report(&mut r, &ended.outcome, ended.manipulations, o.time_before_s + ended.session_s);
    let (before, unrecorded_before) = o.instrument_before;
    r.set_instrument_time(&before.plus(&ended.instrument_time), unrecorded_before + ended.unrecorded.instrument_s);
    write_outputs(args, &r, &o.dir);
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

/// The report (build-report.json, then stdout) and the SVG. A report that cannot be saved or an
/// SVG that cannot be written is said on stderr; the report is printed whatever happens.
fn write_outputs(args: &BuildArgs, r: &BuildReport, dir: &std::path::Path) {
    let json = r.json();
    let report = dir.join("build-report.json");
    if let Err(e) = crate::util::atomic_write(&report, format!("{json}\n").as_bytes()) {
        eprintln!("error: write {}: {e}", report.display());
    }
    let svg_path = args.svg.clone().unwrap_or_else(|| dir.join("build.svg"));
    // Drawn from the run directory as `mamstm report` draws it; written beside and renamed
    // over: a link at the name is replaced, never written through.
    let svg = crate::report::build_svg(dir)
        .map_err(std::io::Error::other)
        .and_then(|s| crate::util::atomic_write(&svg_path, s.as_bytes()));
    if let Err(e) = &svg {
        eprintln!("error: write {}: {e} (the SVG of the final positions)", svg_path.display());
    }
    let page = crate::report::write(dir, None);
    if let Err(e) = &page {
        eprintln!("error: the build's report: {e:#}");
    }
    if args.flags.json {
        println!("{json}");
    } else {
        print!("{}", r.text());
        if svg.is_ok() {
            println!("SVG of the final positions: {}", svg_path.display());
        }
        if let Ok(w) = &page {
            println!("report: {}", w.page.display());
        }
    }
}

/// The files a build reads, which `--svg` must never name: the structure, its species' inputs,
/// input.json, the config, and on a resume every file of the run directory.
fn protected_files(args: &BuildArgs) -> Vec<std::path::PathBuf> {
    let c = &args.flags.common;
    let mut out = vec![c.input.clone(), c.config.clone()];
    if let Some(s) = &args.structure {
        out.push(s.clone());
        if let Ok(st) = Structure::load(s) {
            out.extend(st.inputs.into_iter().flatten());
        }
    }
    if let Some(dir) = &args.resume {
        out.extend(std::fs::read_dir(dir).into_iter().flatten().flatten().map(|e| e.path()));
    }
    out
}

/// Whether two paths name one file: the same canonical path, or (Unix) the same inode, so a
/// link or a second hard link to it counts.
fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    let (Ok(ca), Ok(cb)) = (std::fs::canonicalize(a), std::fs::canonicalize(b)) else {
        return false;
    };
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(ma), Ok(mb)) = (std::fs::metadata(a), std::fs::metadata(b))
            && (ma.dev(), ma.ino()) == (mb.dev(), mb.ino())
        {
            return true;
        }
    }
    ca == cb
}

/// `--svg FILE` is checked before the build starts: it is replaced at the end, so it must be
/// an SVG (never the journal, the structure or an input file, by name, link or hard link) in a
/// directory that exists.
fn check_svg_path(svg: Option<&std::path::Path>, protected: &[std::path::PathBuf]) -> anyhow::Result<()> {
    let Some(p) = svg else { return Ok(()) };
    if let Some(f) = protected.iter().find(|f| same_file(p, f)) {
        bail!(
            "--svg {}: is {}, a file the build reads; allowed: a new .svg file",
            p.display(),
            f.display()
        );
    }
    let is_svg = p.extension().is_some_and(|e| e.eq_ignore_ascii_case("svg"));
    if !is_svg {
        bail!(
            "--svg {}: allowed: a file name ending in .svg (it is overwritten at the end)",
            p.display()
        );
    }
    if p.is_dir() {
        bail!("--svg {}: is a directory; allowed: a file name ending in .svg", p.display());
    }
    let parent = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    if !parent.is_dir() {
        bail!("--svg {}: directory {} does not exist", p.display(), parent.display());
    }
    Ok(())
}
