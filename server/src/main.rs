//! The `slamboard` binary: parses the command line and delegates.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = slamboard_server::cli::Cli::parse();
    slamboard_server::cli::run(cli)
}
