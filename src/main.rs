//! The `mamstm` binary: parse the command line and dispatch.

fn main() -> std::process::ExitCode {
    mamstm::cli::main()
}
