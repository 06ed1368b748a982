//! The `nashformer` command: arguments parsed, one library call per command (see
//! [`commands`]).

mod commands;

use clap::Parser;

// mimalloc: measured faster than the system allocator for training (see docs/model.md).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> std::process::ExitCode {
    // candle asks the system for the number of CPUs at every matrix product (a system call
    // each: 2 % of a game-aware training step by perf) unless RAYON_NUM_THREADS says it,
    // so say it once, as rayon would count: before any thread exists.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        if let Ok(n) = std::thread::available_parallelism() {
            std::env::set_var("RAYON_NUM_THREADS", n.to_string());
        }
    }
    let args = commands::Cli::parse();
    match commands::run(args) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {}", message(&err));
            std::process::ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line, `outer: cause: ...`, each cause left out where the
/// message before it already says it (library errors name their cause in their own text).
fn message(err: &anyhow::Error) -> String {
    let mut out = err.to_string();
    for cause in err.chain().skip(1) {
        let text = cause.to_string();
        if !out.contains(&text) {
            out += ": ";
            out += &text;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::message;

    #[derive(Debug, thiserror::Error)]
    #[error("{path}: {source}")]
    struct Named {
        path: &'static str,
        source: std::io::Error,
    }

    #[test]
    fn a_cause_already_in_the_message_is_said_once() {
        let io = || std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory (os error 2)");
        let err = anyhow::Error::new(Named { path: "x.tfrecord", source: io() });
        assert_eq!(message(&err), "x.tfrecord: No such file or directory (os error 2)");
        let err = anyhow::Error::new(Named { path: "x.tfrecord", source: io() }).context("reading the training data");
        assert_eq!(message(&err), "reading the training data: x.tfrecord: No such file or directory (os error 2)");
        let plain = anyhow::Error::new(io()).context("opening y");
        assert_eq!(message(&plain), "opening y: No such file or directory (os error 2)");
    }
}
