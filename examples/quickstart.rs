//! The quick-start experiment (the README's first command): Markovian and non-Markovian Push-T
//! demos, one `T_o = 2` low-dim Diffusion Policy trained on each, a sweep of `T_exec`, and the
//! table and success-horizon plot in `results/quickstart/`.
//!
//! ```text
//! cargo run --release --example quickstart                       # the defaults
//! cargo run --release --example quickstart -- --print-config     # every setting
//! cargo run --release --example quickstart -- --set demos=200 --set sweep.episodes=100
//! ```
//! Takes the same options as `olx quickstart` (see [`olx::quickstart`]).

use clap::Parser;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    olx::cli::init_threads();
    let args = std::iter::once("olx".to_string())
        .chain(std::iter::once("quickstart".to_string()))
        .chain(std::env::args().skip(1));
    match olx::cli::run(olx::cli::Cli::parse_from(args)) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
