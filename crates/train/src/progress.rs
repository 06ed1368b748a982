//! Progress on stderr: one line redrawn in place in a terminal; in a file or a pipe, a
//! line at most every [`LOG_EVERY`] and always the last one, so that logs stay readable.

use std::io::{IsTerminal, Stderr, Write};
use std::time::{Duration, Instant};

/// How often a progress line is written where stderr is not a terminal.
pub const LOG_EVERY: Duration = Duration::from_secs(5);

/// A progress line, shown as it changes; closed (its last state written, the terminal's
/// line ended) by [`Progress::finish`] or when dropped, an early error return included.
pub struct Progress<W: Write = Stderr> {
    out: W,
    in_place: bool,
    every: Duration,
    last_written: Option<Instant>,
    /// The newest line not written yet (not in place), or whether a line is on screen
    /// (in place: `Some` of an empty string).
    pending: Option<String>,
}

impl Progress<Stderr> {
    /// Progress on stderr, redrawn in place where stderr is a terminal.
    pub fn stderr() -> Self {
        let err = std::io::stderr();
        let in_place = err.is_terminal();
        Self::new(err, in_place, LOG_EVERY)
    }
}

impl<W: Write> Progress<W> {
    /// Progress written to `out`: in place (carriage returns), or a line at most every
    /// `every` plus the last.
    pub fn new(out: W, in_place: bool, every: Duration) -> Self {
        Self { out, in_place, every, last_written: None, pending: None }
    }

    /// Shows `line` (no line end in it). Write errors are ignored: progress is advisory.
    pub fn update(&mut self, line: &str) {
        if self.in_place {
            let _ = write!(self.out, "\r{line}   ");
            let _ = self.out.flush();
            self.pending = Some(String::new());
            return;
        }
        let now = Instant::now();
        if self.last_written.is_none_or(|t| now.duration_since(t) >= self.every) {
            let _ = writeln!(self.out, "{line}");
            self.last_written = Some(now);
            self.pending = None;
        } else {
            self.pending = Some(line.to_string());
        }
    }

    /// Writes what is left and ends the line.
    pub fn finish(self) {}

    fn close(&mut self) {
        match self.pending.take() {
            Some(_) if self.in_place => {
                let _ = writeln!(self.out);
            }
            Some(line) => {
                let _ = writeln!(self.out, "{line}");
            }
            None => {}
        }
    }

    /// The writer, for tests.
    #[cfg(test)]
    fn out(&self) -> &W {
        &self.out
    }
}

impl<W: Write> Drop for Progress<W> {
    fn drop(&mut self) {
        self.close();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(p: &Progress<Vec<u8>>) -> String {
        String::from_utf8(p.out().clone()).unwrap()
    }

    #[test]
    fn a_log_gets_the_first_and_the_last_line() {
        let mut p = Progress::new(Vec::new(), false, Duration::from_secs(3600));
        for i in 1..=5 {
            p.update(&format!("{i}/5"));
        }
        assert_eq!(text(&p), "1/5\n");
        p.close();
        assert_eq!(text(&p), "1/5\n5/5\n");
        p.close();
        assert_eq!(text(&p), "1/5\n5/5\n", "closing twice writes nothing more");
    }

    #[test]
    fn a_log_with_no_interval_gets_every_line_once() {
        let mut p = Progress::new(Vec::new(), false, Duration::ZERO);
        p.update("1/2");
        p.update("2/2");
        p.close();
        assert_eq!(text(&p), "1/2\n2/2\n");
    }

    #[test]
    fn a_terminal_redraws_one_line_and_ends_it() {
        let mut p = Progress::new(Vec::new(), true, LOG_EVERY);
        p.update("1/2");
        p.update("2/2");
        p.close();
        assert_eq!(text(&p), "\r1/2   \r2/2   \n");
        let mut quiet = Progress::new(Vec::new(), true, LOG_EVERY);
        quiet.close();
        assert_eq!(text(&quiet), "", "no line end without a line");
    }
}
