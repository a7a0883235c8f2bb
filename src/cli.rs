//! The command line: `mamstm run | bench | check | …`, parsed with clap.

use crate::config::{Common, load};
use clap::{Args, Parser, Subcommand};
use std::process::ExitCode;

/// Autonomous STM manipulation of single molecules and atoms, learnt by Q-learning with virtual goals.
#[derive(Debug, Parser)]
#[command(name = "mamstm", version, about, long_about = None)]
pub struct Cli {
    /// What to do (default: `run`, the TUI on the simulator).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Validate input.json and the config, then print a summary.
    Check(CheckArgs),
    /// Run the learning-curve benchmark of the paper's Fig 12 on the simulator.
    Bench(crate::bench::BenchArgs),
    /// Move molecules to their goals, learning as it goes (TUI; --headless for lines on stdout).
    Run(crate::launch::RunArgs),
    /// Detect adsorbates in a Nanonis .sxm or CreaTec .dat scan
    Detect(crate::vision::cli::DetectArgs),
    /// Score the detector on scenes with ground truth (precision, recall, F1, RMSE vs. the Cramér–Rao bound).
    DetectBench(crate::vision::bench_cli::DetectBenchArgs),
    /// Connect to the configured instrument read-only and report what a session would use (exit 1 with the reasons when it could not start).
    Preflight(crate::preflight::PreflightArgs),
    /// Serve the simulated instrument over the Nanonis TCP protocol.
    SimServer(crate::instrument::nanonis::server::SimServerArgs),
    /// Measure the Action Space Mask: sweep (v, z) with back-and-forth lateral manipulations.
    Mask(crate::asm::MaskArgs),
    /// Build a structure: many blocks to many target sites, planned, re-planned, learnt as it goes.
    Build(crate::assembly::cli::BuildArgs),
    /// List run directories: state (finished, aborted, crashed, running), manipulations, goals, last activity, attachable.
    Runs(crate::runs::RunsArgs),
    /// Take over a live run in the TUI (q detaches, the run goes on), or --json for its stream.
    Attach(crate::ui::attach::AttachArgs),
    /// One command to a live run: pause, resume, abort, mode M, epsilon X, goal add X Y, goal delete, skip, replan, status.
    Ctl(crate::host::ctl::CtlArgs),
}

/// `mamstm check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Input and config files.
    #[command(flatten)]
    pub common: Common,
    /// Print the reference of every input.json key (meaning, unit, default, range, paper section).
    #[arg(long)]
    pub explain: bool,
}

fn check(args: &CheckArgs) -> anyhow::Result<()> {
    if args.explain {
        print!("{}", crate::config::explain::markdown());
        return Ok(());
    }
    let (input, settings) = load(&args.common)?;
    println!("input:   {}", args.common.input.display());
    println!("config:  {}", args.common.config.display());
    println!("mode:    {}", input.raw.mode.name());
    println!("agent:   {} (docs/agents.md)", input.raw.agent.name());
    println!("|S|:     {} = {} d × {} φ", input.states.len(), input.states.d.len, input.states.phi.len);
    // Each mode has its own mask, so its own |A| and table: the one a run starts in comes first.
    let other = match input.raw.mode {
        crate::config::input::Mode::Vertical => crate::config::input::Mode::Lateral,
        crate::config::input::Mode::Lateral => crate::config::input::Mode::Vertical,
    };
    for mode in [input.raw.mode, other] {
        let a = input.actions_for(mode);
        println!(
            "|A| {:<8} {} = {} of {} (v, z) pairs × {} positions (unmasked {}); Q-table {:.1} MiB in memory (f32)",
            mode.name(),
            a.len(),
            a.mask.pairs.len(),
            a.v.len * a.z.len,
            a.n_pos(),
            a.unmasked_len(),
            crate::config::memory::table_mib(input.states.len(), a.len()),
        );
    }
    println!("Q-table files are compressed (untried entries are zeros: a fresh table is well under 1% of its memory size)");
    println!(
        "memory:  limit {:.0} MiB per Q-table ([memory] max_qtable_mib; physical {:.0} MiB)",
        crate::config::memory::limit_mib(settings.memory.max_qtable_mib),
        crate::config::memory::physical_mib()
    );
    println!("a_max:   {} nm", input.a_max_nm());
    println!("goal:    radius {} nm", input.raw.goal.radius_nm);
    println!(
        "safety:  |v| <= {} mV, z <= {} nm, I <= {} pA",
        settings.safety.max_bias_mV, settings.safety.max_approach_nm, settings.safety.i_max_pA
    );
    let i = &settings.instrument;
    match i.kind {
        crate::config::settings::InstrumentKind::Sim => println!("instrument: simulator (I_max early stop simulated)"),
        crate::config::settings::InstrumentKind::Nanonis => println!(
            "instrument: Nanonis at {}:{} (control {}); I_max {} pA honoured by a software watch of Current.Get every {} ms (Bias.Pulse has no threshold)",
            i.nanonis.host, i.nanonis.port, i.nanonis.control_port, input.raw.vertical.i_max_pA, i.nanonis.poll_ms
        ),
        crate::config::settings::InstrumentKind::Createc => println!(
            "instrument: CreaTec STMAFM ({}, {:?} API, {:?} transport); I_max is NOT a hardware stop (tip-form has no current threshold, docs/createc.md)",
            i.createc.prog_id, i.createc.api, i.createc.transport
        ),
    }
    for w in input.warnings.iter().chain(&settings.warnings()) {
        println!("warning: {w}");
    }
    Ok(())
}

/// The exit code of a command that chooses its own.
fn exit(r: anyhow::Result<ExitCode>) -> ExitCode {
    r.unwrap_or_else(|e| {
        print_error(&e);
        ExitCode::FAILURE
    })
}

/// Longest line of an error message shown (a parser quotes the offending line of the file): a
/// longer one keeps its start and its end (where `allowed: …` is).
const ERROR_LINE_MAX: usize = 1000;

/// `error: …` on stderr, safe for a terminal whatever the input held: control characters are
/// escaped, long lines (a 10 MB one-line file quoted by the parser) cut.
fn print_error(e: &anyhow::Error) {
    let text = format!("{e:#}");
    let lines: Vec<String> = text.lines().take(12).map(clean_line).collect();
    eprintln!("error: {}", lines.join("\n"));
}

/// One line, control characters escaped, its middle cut when over [`ERROR_LINE_MAX`] characters.
fn clean_line(line: &str) -> String {
    let chars: Vec<char> = line.chars().collect();
    let keep = ERROR_LINE_MAX / 2;
    let shown: Vec<char> = if chars.len() > ERROR_LINE_MAX {
        let cut: Vec<char> = " … ".chars().collect();
        [&chars[..keep], &cut[..], &chars[chars.len() - keep..]].concat()
    } else {
        chars
    };
    let mut out = String::new();
    for c in shown {
        match c {
            '\t' => out.push(' '),
            c if c.is_control() => out.extend(c.escape_default()),
            c => out.push(c),
        }
    }
    out
}

/// Runs the program; errors print as one line without a backtrace.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    quiet_stdout_failures();
    // `println!` panics when stdout fails (a full disk, a closed pipe with SIGPIPE ignored):
    // that is one error line and exit 1, never a panic's message and 101.
    match std::panic::catch_unwind(move || dispatch(cli)) {
        Ok(code) => code,
        Err(p) => match stdout_failure(p.as_ref()) {
            Some(why) => {
                eprintln!("error: {why}");
                ExitCode::FAILURE
            }
            None => std::panic::resume_unwind(p),
        },
    }
}

/// The standard library's panic message when printing to stdout failed.
const STDOUT_FAILED: &str = "failed printing to stdout";

/// What failed, when a panic is `println!`'s on a failing stdout.
fn stdout_failure(payload: &(dyn std::any::Any + Send)) -> Option<String> {
    let text = (payload.downcast_ref::<String>().map(String::as_str)).or(payload.downcast_ref::<&str>().copied())?;
    text.strip_prefix(STDOUT_FAILED).map(|e| format!("cannot write to stdout{e}"))
}

/// Keeps the default panic report for every panic but a failing stdout's (said in one line).
fn quiet_stdout_failures() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if stdout_failure(info.payload()).is_none() {
            default(info);
        }
    }));
}

/// Runs the command the line names.
fn dispatch(cli: Cli) -> ExitCode {
    if matches!(
        cli.command,
        Some(
            Command::Check(_)
                | Command::Runs(_)
                | Command::Detect(_)
                | Command::Bench(_)
                | Command::DetectBench(_)
                | Command::Ctl(_)
                | Command::Preflight(_)
        )
    ) {
        quiet_on_closed_pipe();
    }
    let result = match cli.command {
        Some(Command::Run(a)) => return exit(crate::launch::run(&a)),
        Some(Command::Build(a)) => return exit(crate::assembly::cli::run(&a)),
        Some(Command::Check(a)) => check(&a),
        Some(Command::Bench(a)) => crate::bench::run(&a),
        Some(Command::Detect(a)) => crate::vision::cli::run(&a),
        Some(Command::DetectBench(a)) => crate::vision::bench_cli::run(&a),
        Some(Command::SimServer(a)) => crate::instrument::nanonis::server::run(a),
        Some(Command::Mask(a)) => crate::asm::cli::run(&a),
        Some(Command::Runs(a)) => crate::runs::run(&a),
        Some(Command::Attach(a)) => return exit(crate::ui::attach::run(&a)),
        Some(Command::Ctl(a)) => return exit(crate::host::ctl::run(&a)),
        Some(Command::Preflight(a)) => return exit(crate::preflight::run(&a)),
        None => match Cli::parse_from(["mamstm", "run"]).command {
            Some(Command::Run(a)) => return exit(crate::launch::run(&a)),
            _ => unreachable!("`run` parses as Run"),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            print_error(&e);
            ExitCode::FAILURE
        }
    }
}

/// For commands that only print (no instrument, no run; `ctl` has sent its command by then): a reader that went away (`mamstm runs |
/// head -1`) ends the process quietly, as it does any Unix tool, instead of a panic in `println!`
/// (Rust ignores SIGPIPE). Commands that drive an instrument keep it ignored and handle the error.
fn quiet_on_closed_pipe() {
    // SAFETY: restoring the default disposition of one signal before any thread is started.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(test)]
mod error_line_tests {
    use super::{ERROR_LINE_MAX, clean_line};

    #[test]
    fn error_lines_keep_their_ends_and_never_carry_control_characters() {
        assert_eq!(clean_line("a\tb"), "a b");
        assert_eq!(clean_line("esc \u{1b}[2J"), "esc \\u{1b}[2J");
        let long = format!("file.toml: {}: allowed: 1 … 10", "x".repeat(5000));
        let c = clean_line(&long);
        assert!(c.chars().count() <= ERROR_LINE_MAX + 3, "{}", c.len());
        assert!(c.starts_with("file.toml: ") && c.ends_with("allowed: 1 … 10") && c.contains(" … "), "{c}");
        let ordinary = "x".repeat(ERROR_LINE_MAX);
        assert_eq!(clean_line(&ordinary), ordinary, "up to the limit nothing is cut");
    }
}
