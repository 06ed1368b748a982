//! The `nashformer` command: arguments parsed, one library call per command (see
//! [`commands`]).

mod commands;

use clap::Parser;

// mimalloc: measured faster than the system allocator for training (see docs/model.md).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    let args = commands::Cli::parse();
    match commands::run(args) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
