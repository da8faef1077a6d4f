//! The `slamboard` binary: parses the command line and delegates.

use clap::Parser;

/// mimalloc instead of the system allocator: glibc keeps each freed 19 MiB argon2 block in
/// one of up to 8 arenas per core, so a login flood left the server at 314 MB for good
/// (`bench/login_flood.py`); mimalloc gives such blocks back.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    let cli = slamboard_server::cli::Cli::parse();
    slamboard_server::cli::run(cli)
}
