//! Command-line interface (SPEC 4): one clap structure, one module per subcommand.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub mod eval;

/// slamboard: SLAM benchmark challenges with evo-exact ATE and SubT-MRS robustness.
#[derive(Debug, Parser)]
#[command(name = "slamboard", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Evaluate one estimate against one ground truth with exactly the server's code.
    Eval(eval::EvalArgs),
    /// Run the web server with an in-process evaluator worker.
    Serve(ServeArgs),
    /// Run an evaluator worker only, on the same data directory.
    Worker(DataDirArgs),
    /// Administration (organisers, tracks).
    Admin(DataDirArgs),
    /// Check trajectory files offline with the server's upload validation.
    Validate(DataDirArgs),
    /// Upload a submission to a server.
    Submit(DataDirArgs),
    /// Show a submission's status.
    Status(DataDirArgs),
    /// Write a consistent copy of the database.
    Backup(DataDirArgs),
}

/// Options of `serve`.
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// Address to listen on.
    #[arg(long, env = "SLAMBOARD_BIND", default_value = "127.0.0.1:8080")]
    pub bind: String,
    /// Data directory (database and file store).
    #[arg(long, env = "SLAMBOARD_DATA_DIR", default_value = "./slamboard-data")]
    pub data_dir: PathBuf,
    /// Seed the demo challenge on first start.
    #[arg(long, env = "SLAMBOARD_DEMO")]
    pub demo: bool,
}

/// Options shared by subcommands that only need the data directory.
#[derive(Debug, clap::Args)]
pub struct DataDirArgs {
    /// Data directory (database and file store).
    #[arg(long, env = "SLAMBOARD_DATA_DIR", default_value = "./slamboard-data")]
    pub data_dir: PathBuf,
}

/// Runs a parsed command line and returns the process exit code.
pub fn run(cli: Cli) -> ExitCode {
    match cli.command {
        Command::Eval(args) => eval::run(&args),
        _ => {
            eprintln!("slamboard: this subcommand is not available in this build yet");
            ExitCode::from(1)
        }
    }
}
