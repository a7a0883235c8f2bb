//! `mamstm sim-server`: the simulated instrument served over the Nanonis TCP protocol, in the
//! controller dialect the flags choose (docs/nanonis.md).

use crate::instrument::nanonis::dialect::{Dialect, GrabOrder, SignalGen, TipRecLayout};
use crate::instrument::nanonis::server::{Fault, port_range, sim_with};
use std::io::Write as _;
use std::net::IpAddr;
use std::path::PathBuf;

/// `mamstm sim-server`.
#[derive(Debug, Clone, clap::Args)]
pub struct SimServerArgs {
    /// Address to listen on (loopback by default: the server has no authentication).
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: IpAddr,
    /// First port; the server listens on this and the following ports, like Nanonis.
    #[arg(long, default_value_t = 6501)]
    pub port: u16,
    /// How many consecutive ports to listen on (Nanonis offers up to 4 connections).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u16).range(1..=8))]
    pub ports: u16,
    /// Signal index generation: slots (up to R10862: 0–23, Signals.InSlotsGet) or rt (R11798+:
    /// 0–127, Signals.NamesGet; InSlotsGet refused).
    #[arg(long, value_enum, default_value_t = SignalGen::Rt)]
    pub signals: SignalGen,
    /// Index of Z in that space (default: 14 in slots, 30 in rt).
    #[arg(long, value_name = "INDEX")]
    pub topo_channel: Option<u32>,
    /// Index of the current in that space (default: 0 in slots, 3 in rt).
    #[arg(long, value_name = "INDEX")]
    pub current_channel: Option<u32>,
    /// TipRec.DataGet orientation.
    #[arg(long, value_enum, default_value_t = TipRecLayout::RowsChannels)]
    pub tiprec: TipRecLayout,
    /// Scan.FrameDataGrab row order.
    #[arg(long, value_enum, default_value_t = GrabOrder::Acquisition)]
    pub grab_rows: GrabOrder,
    /// Start with continuous scan on (a frame that ends starts the next at once).
    #[arg(long)]
    pub continuous: bool,
    /// Seed of the simulated surface.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A molecule at X,Y nm (repeatable; default: one at the origin).
    #[arg(long = "molecule", value_name = "X,Y", value_parser = parse_point, allow_hyphen_values = true)]
    pub molecules: Vec<(f64, f64)>,
    /// The scan frame the controller has at start, X,Y,SIDE nm (a square; default 0,0,6).
    #[arg(long, value_name = "X,Y,SIDE", value_parser = parse_frame, allow_hyphen_values = true)]
    pub frame: Option<(f64, f64, f64)>,
    /// Write every request as a JSON line to this file.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Inject a one-shot fault: drop:CMD[:drag], stall:CMD[:drag], error:CMD:DESCRIPTION (repeatable).
    #[arg(long, value_name = "SPEC")]
    pub fault: Vec<Fault>,
}

/// `X,Y` in nm, both finite.
fn parse_point(s: &str) -> Result<(f64, f64), String> {
    match numbers(s)?.as_slice() {
        [x, y] => Ok((*x, *y)),
        _ => Err(format!("{s:?}: expected X,Y (nm)")),
    }
}

/// `X,Y,SIDE` in nm, SIDE 1 … 1000.
fn parse_frame(s: &str) -> Result<(f64, f64, f64), String> {
    match numbers(s)?.as_slice() {
        [x, y, side] if (1.0..=1000.0).contains(side) => Ok((*x, *y, *side)),
        [_, _, side] => Err(format!("{s:?}: SIDE = {side} nm: allowed 1 … 1000")),
        _ => Err(format!("{s:?}: expected X,Y,SIDE (nm)")),
    }
}

fn numbers(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|w| {
            w.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("{w:?} is not a number"))
        })
        .collect()
}

/// Runs the server until Ctrl-C.
pub fn run(args: SimServerArgs) -> anyhow::Result<()> {
    if !args.bind.is_loopback() {
        eprintln!(
            "warning: listening on {} — anyone who can reach it can drive the simulated instrument",
            args.bind
        );
    }
    let ports = port_range(args.port, args.ports)?;
    let dialect = dialect_of(&args)?;
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async {
        let molecules = if args.molecules.is_empty() {
            vec![(0.0, 0.0)]
        } else {
            args.molecules.clone()
        };
        let sim = sim_with(args.seed, &molecules);
        if let Some((x, y, side)) = args.frame {
            let px = sim.handle().world().frame.pixels.0;
            sim.handle().world().frame = crate::image::ScanFrame::square((x, y), side, px);
        }
        let server = crate::instrument::nanonis::server::SimServer::start(args.bind, &ports, sim, dialect, args.record.clone()).await?;
        args.fault.iter().for_each(|f| server.handle().inject(f.clone()));
        let list: Vec<String> = server.addrs().iter().map(|a| a.to_string()).collect();
        // A closed stdout must not end the simulated instrument (println! would panic).
        let _ = writeln!(std::io::stdout(), "sim-server listening on {}", list.join(", "));
        tokio::signal::ctrl_c().await?;
        Ok(())
    })
}

/// The controller behaviour the flags ask for; indexes checked against the generation's range.
pub fn dialect_of(args: &SimServerArgs) -> anyhow::Result<Dialect> {
    let mut d = Dialect::of(args.signals);
    let most = match args.signals {
        SignalGen::Slots => 23,
        SignalGen::Rt => 127,
    };
    for (flag, v) in [("--topo-channel", args.topo_channel), ("--current-channel", args.current_channel)] {
        if let Some(v) = v.filter(|v| *v > most) {
            anyhow::bail!("{flag} {v}: allowed 0 … {most} with --signals {:?}", args.signals);
        }
    }
    d.z = args.topo_channel.unwrap_or(d.z);
    d.current = args.current_channel.unwrap_or(d.current);
    if d.z == d.current {
        anyhow::bail!("--topo-channel and --current-channel are both {}: they must differ", d.z);
    }
    (d.tiprec, d.grab, d.continuous) = (args.tiprec, args.grab_rows, args.continuous);
    Ok(d)
}
