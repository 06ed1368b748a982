//! The `nashformer` command.

pub(crate) mod cli;
mod evaluation;
mod progress;
mod render;
mod study;
mod train;

use clap::Parser;

// mimalloc: measured faster than the system allocator for training (see docs/model.md).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
