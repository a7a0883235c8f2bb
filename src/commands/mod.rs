//! The command line: `mamstm run | build | bench | check | …`, parsed with clap. One file per
//! subcommand holds its flags and wiring over the engine (which knows nothing of clap);
//! `launcher` is what `run` and `build` share.

pub mod attach;
pub mod bench;
pub mod build;
pub mod check;
pub mod ctl;
pub mod detect;
pub mod detect_bench;
pub mod files;
pub mod launcher;
pub mod mask;
pub mod preflight;
pub mod report;
pub mod run;
pub mod runs;
pub mod sim_server;
pub mod values;

use clap::{Parser, Subcommand};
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
    Check(check::CheckArgs),
    /// Run the learning-curve benchmark of the paper's Fig 12 on the simulator.
    Bench(bench::BenchArgs),
    /// Move molecules to their goals, learning as it goes (TUI; --headless for lines on stdout).
    Run(run::RunArgs),
    /// Detect adsorbates in a Nanonis .sxm or CreaTec .dat scan, or a .gsf image a run kept
    Detect(detect::DetectArgs),
    /// Score the detector on scenes with ground truth (precision, recall, F1, RMSE vs. the Cramér–Rao bound).
    DetectBench(detect_bench::DetectBenchArgs),
    /// Connect to the configured instrument read-only and report what a session would use (exit 1 with the reasons when it could not start).
    Preflight(preflight::PreflightArgs),
    /// Serve the simulated instrument over the Nanonis TCP protocol.
    SimServer(sim_server::SimServerArgs),
    /// Measure the Action Space Mask: sweep (v, z) with back-and-forth lateral manipulations.
    Mask(mask::MaskArgs),
    /// Build a structure: many blocks to many target sites, planned, re-planned, learnt as it goes.
    Build(build::BuildArgs),
    /// List run directories: state (finished, aborted, crashed, running), manipulations, goals, last activity, attachable.
    Runs(runs::RunsArgs),
    /// Write the HTML report of a run or build with its figures (SVG and PNG): the map over the STM image, manipulations per goal, rewards, distances.
    Report(report::ReportArgs),
    /// Take over a live run in the TUI (q detaches, the run goes on), or --json for its stream.
    Attach(attach::AttachArgs),
    /// One command to a live run: pause, resume, abort, mode M, epsilon X, goal add X Y, goal delete, skip, replan, tip-changed, status.
    Ctl(ctl::CtlArgs),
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
                | Command::Report(_)
        )
    ) {
        quiet_on_closed_pipe();
    }
    let result = match cli.command {
        Some(Command::Run(a)) => return exit(run::run(&a)),
        Some(Command::Build(a)) => return exit(build::run(&a)),
        Some(Command::Check(a)) => check::run(&a),
        Some(Command::Bench(a)) => bench::run(&a),
        Some(Command::Detect(a)) => detect::run(&a),
        Some(Command::DetectBench(a)) => detect_bench::run(&a),
        Some(Command::SimServer(a)) => sim_server::run(a),
        Some(Command::Mask(a)) => mask::run(&a),
        Some(Command::Runs(a)) => runs::run(&a),
        Some(Command::Report(a)) => report::run(&a),
        Some(Command::Attach(a)) => return exit(attach::run(&a)),
        Some(Command::Ctl(a)) => return exit(ctl::run(&a)),
        Some(Command::Preflight(a)) => return exit(preflight::run(&a)),
        None => match Cli::parse_from(["mamstm", "run"]).command {
            Some(Command::Run(a)) => return exit(run::run(&a)),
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
