//! The `olx` command-line tool (see `olx --help` and [`olx::cli`]).

use clap::Parser;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    olx::cli::init_threads();
    let cli = olx::cli::Cli::parse();
    match olx::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // Every error's message already includes its cause.
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
