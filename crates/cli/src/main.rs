//! The `nashformer` command: arguments parsed, one library call per command (see
//! [`commands`]).

mod commands;

use clap::Parser;

// mimalloc: measured faster than the system allocator for training (see docs/model.md).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// mimalloc hands memory that stays free for a while back to the system, and training
/// frees and reallocates its graphs every step: the pages then come back as page faults
/// whose memory the kernel zeroes (measured: 48,000 faults and 1.1 s of system time in 200
/// base training steps; without purging 1,500 faults, and the steps 18 % faster in one
/// A/B, the same in another: it helps where the host makes faults expensive). The
/// option is read from the environment when the process loads, before `main`, so the
/// binary starts itself again once with `MIMALLOC_PURGE_DELAY=-1` (never purge), unless
/// the variable is set already; where that cannot be done it goes on as it is.
fn keep_freed_memory() {
    #[cfg(target_os = "linux")]
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        use std::os::unix::process::CommandExt;
        let mut args = std::env::args_os();
        let mut me = std::process::Command::new("/proc/self/exe");
        if let Some(arg0) = args.next() {
            me.arg0(arg0);
        }
        // `exec` returns only when it failed.
        let _failed = me.args(args).env("MIMALLOC_PURGE_DELAY", "-1").exec();
    }
}

fn main() -> std::process::ExitCode {
    keep_freed_memory();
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
