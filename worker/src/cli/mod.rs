//! One module per subcommand. Each exposes `Args` (clap) and `run(Args) -> ExitCode`;
//! exit code 2 means bad input, with a one-line error on stderr.

pub mod bench;
pub mod evaluate;
pub mod serve;

/// Prints `error: msg` and returns exit code 2.
pub fn fail(msg: &str) -> std::process::ExitCode {
    eprintln!("error: {msg}");
    std::process::ExitCode::from(2)
}
