//! `mamstm mask`: measure the Action Space Mask on the simulator (or, with `--instrument`, on
//! the configured instrument) and write mask.json, mask.csv and drags.csv into a run directory.

use crate::asm::rig::simulated;
use crate::asm::{Headless, MaskPlan, measure_mask, output};
use crate::config::input::Input;
use crate::config::mask_file::{MaskFileDoc, Verdict};
use crate::config::settings::InstrumentKind;
use crate::instrument::safety::Guarded;
use crate::instrument::sim::SimHandle;
use anyhow::Context;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// `mamstm mask`.
#[derive(Debug, clap::Args)]
pub struct MaskArgs {
    /// Input and config files.
    #[command(flatten)]
    pub common: super::files::Common,
    /// Drag length d_lat (distance between the two fixed points), nm.
    #[arg(long, default_value_t = 5.0)]
    pub d_lat: f64,
    /// A drag counts as "moved" when the moiety went at least this fraction of d_lat.
    #[arg(long, default_value_t = 0.5)]
    pub moved_fraction: f64,
    /// Drags per (v, z) pair; the verdict is the majority (any pick-up: picked up).
    #[arg(long, default_value_t = 1)]
    pub repeats: u32,
    /// Output directory (default: a new runs/<UTC timestamp>-mask/).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Seed of the simulated surface, its responses and its images.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Use the instrument configured in [instrument] instead of the simulator.
    #[arg(long)]
    pub instrument: bool,
}

/// Runs the subcommand.
pub fn run(args: &MaskArgs) -> anyhow::Result<()> {
    let (input, settings) = args.common.load()?;
    let mut plan = MaskPlan::from_input(&input, &settings, args.d_lat);
    plan.moved_fraction = args.moved_fraction;
    plan.repeats = args.repeats;
    if args.instrument && settings.instrument.kind == InstrumentKind::Createc {
        anyhow::bail!(
            "mamstm mask --instrument: instrument.kind = \"createc\" is not supported here yet (only \"nanonis\"); measure the mask on the simulator or with Nanonis"
        );
    }
    // Before anything connects or moves: a plan outside the envelope, or an output that
    // cannot be written, would only fail after the sweep.
    plan.check(&settings.safety)?;
    let out = match &args.out {
        Some(d) => {
            output::prepare(d).with_context(|| format!("--out {}: cannot write the mask there", d.display()))?;
            d.clone()
        }
        None => output::new_mask_dir(Path::new(&settings.journal.runs_dir))?,
    };
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    if args.instrument && settings.instrument.kind == InstrumentKind::Nanonis {
        let n = &settings.instrument.nanonis;
        let timeout = Duration::from_millis(settings.instrument.timeout_ms);
        let driver = rt
            .block_on(crate::instrument::nanonis::NanonisInstrument::connect(n, timeout))
            .with_context(|| format!("cannot connect to Nanonis at {}:{} (control port {})", n.host, n.port, n.control_port))?;
        let mut inst = Guarded::new(driver, settings.safety.clone(), timeout);
        // The moiety is where the user put the tip with the instrument's own software ("Read Position").
        if plan.start_nm.is_none() {
            plan.start_nm = Some(rt.block_on(crate::instrument::Instrument::tip_position(&mut inst))?);
        }
        let mut hooks = Interactive {
            inner: Headless {
                redeposit: None,
                verbose: true,
                drags: Vec::new(),
            },
        };
        return sweep(&rt, &mut inst, &plan, &mut hooks, &input, &out, None);
    }
    let (mut inst, handle) = simulated(&input, &settings, &mut plan, args.seed);
    let mut hooks = Headless {
        redeposit: Some((std::sync::Arc::new(handle.clone()), 0)),
        verbose: true,
        drags: Vec::new(),
    };
    sweep(&rt, &mut inst, &plan, &mut hooks, &input, &out, Some(&handle))
}

/// Runs the sweep, writes what was measured (also when it stopped early), prints the summary.
fn sweep<I: crate::instrument::Instrument, H: crate::asm::MaskHooks + DragLog>(
    rt: &tokio::runtime::Runtime,
    inst: &mut Guarded<I>,
    plan: &MaskPlan,
    hooks: &mut H,
    input: &Input,
    out: &Path,
    sim: Option<&SimHandle>,
) -> anyhow::Result<()> {
    // Every print here ignores a reader that went away (`mamstm mask | head`): a panic would
    // lose the sweep, on an instrument hours of it.
    let _ = writeln!(
        std::io::stderr(),
        "mask: {} (v, z) pairs x {} repeat(s), d_lat = {} nm, on {}",
        plan.pairs(),
        plan.repeats,
        plan.d_lat_nm,
        crate::instrument::Instrument::describe(inst)
    );
    let t0 = Instant::now();
    let result = rt.block_on(measure_mask(inst, plan, hooks));
    let wall_s = t0.elapsed().as_secs_f64();
    let doc = match &result {
        Ok(d) => d,
        Err(e) => e.partial().context(e.to_string())?,
    };
    output::write_all(out, doc, hooks.drags()).with_context(|| format!("writing {}", out.display()))?;
    let text = output::table(doc) + &summary(doc, input, out, wall_s, sim.map(|h| h.world().clock_s), hooks.drags().len());
    let _ = std::io::stdout().write_all(text.as_bytes());
    result.map(|_| ()).map_err(anyhow::Error::from)
}

/// Hooks that keep the drags for drags.csv.
trait DragLog {
    /// Every drag so far.
    fn drags(&self) -> &[crate::asm::DragRecord];
}

impl DragLog for Headless {
    fn drags(&self) -> &[crate::asm::DragRecord] {
        &self.drags
    }
}

/// On a real instrument: after a pick-up, ask the user at the terminal to re-prepare the moiety
/// and resume (or stop); without a terminal, stop and keep what was measured.
struct Interactive {
    inner: Headless,
}

impl DragLog for Interactive {
    fn drags(&self) -> &[crate::asm::DragRecord] {
        &self.inner.drags
    }
}

impl crate::asm::MaskHooks for Interactive {
    fn on_drag(&mut self, d: &crate::asm::DragRecord) {
        self.inner.on_drag(d);
    }

    fn on_pair(&mut self, p: &crate::config::mask_file::PairRecord, at: crate::asm::hooks::Progress) -> std::ops::ControlFlow<()> {
        self.inner.on_pair(p, at)
    }

    fn on_pickup(&mut self, p: &crate::asm::hooks::Pickup) -> impl std::future::Future<Output = crate::asm::hooks::PickupAction> + Send {
        use std::io::{BufRead, IsTerminal, Write};
        let action = if std::io::stdin().is_terminal() {
            let _ = write!(
                std::io::stderr(),
                "picked up at v = {} mV, z = {} nm. Re-prepare a moiety near ({:.2}, {:.2}) nm, then press Enter to resume (q + Enter stops): ",
                p.v_mv,
                p.z_nm,
                p.fixed.start.0,
                p.fixed.start.1
            );
            let _ = std::io::stderr().flush();
            let mut line = String::new();
            let _ = std::io::stdin().lock().read_line(&mut line);
            if line.trim().eq_ignore_ascii_case("q") || line.is_empty() {
                crate::asm::hooks::PickupAction::Stop
            } else {
                crate::asm::hooks::PickupAction::Resume
            }
        } else {
            let _ = writeln!(
                std::io::stderr(),
                "picked up at v = {} mV, z = {} nm: stopping the sweep (no terminal to ask)",
                p.v_mv,
                p.z_nm
            );
            crate::asm::hooks::PickupAction::Stop
        };
        async move { action }
    }
}

fn summary(doc: &MaskFileDoc, input: &Input, out: &Path, wall_s: f64, sim_s: Option<f64>, drags: usize) -> String {
    let mut s = String::new();
    let moved = doc.pairs.iter().filter(|p| p.verdict == Verdict::Moved).count();
    let _ = writeln!(
        s,
        "moved pairs: {moved} of {}  ->  |A| = {moved} x {} = {}",
        doc.pairs.len(),
        input.actions.n_pos(),
        moved * input.actions.n_pos()
    );
    let _ = match sim_s {
        Some(t) => writeln!(s, "drags: {drags}; wall time {wall_s:.1} s; simulated instrument time {t:.0} s"),
        None => writeln!(s, "drags: {drags}; wall time {wall_s:.1} s"),
    };
    if let Some(why) = &doc.stopped {
        let _ = writeln!(s, "stopped: {why}");
    }
    let _ = writeln!(
        s,
        "wrote {}/mask.json (set input.json \"mask\" to this path), mask.csv, drags.csv",
        out.display()
    );
    s
}

#[cfg(test)]
mod tests {}
