//! The `mamstm` binary: parse the command line and dispatch.

fn main() -> std::process::ExitCode {
    mamstm::commands::main()
}
