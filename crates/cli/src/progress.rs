//! Progress for long loops: an indicatif bar on a terminal, periodic plain lines elsewhere (CI
//! logs), so a run always shows where it is; and [`Stderr`], the [`Reporter`] that shows a
//! training or evaluation run's lines and loops this way.

use std::io::IsTerminal;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use pano_train::reporter::{LoopReport, Reporter};

/// A progress display for `len` units of work.
pub struct Progress {
    bar: Option<ProgressBar>,
    label: String,
    len: u64,
    done: u64,
    start: Instant,
    next_line: u64,
}

impl Progress {
    /// Start a display named `label` for `len` units.
    pub fn new(label: &str, len: u64) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = ProgressBar::new(len);
            bar.set_style(
                ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} (eta {eta})")
                    .expect("valid template")
                    .progress_chars("=> "),
            );
            bar.set_prefix(label.to_string());
            bar
        });
        Self {
            bar,
            label: label.to_string(),
            len,
            done: 0,
            start: Instant::now(),
            next_line: 0,
        }
    }

    /// One more unit done; `msg` (e.g. the current loss) is shown beside the bar.
    pub fn inc(&mut self, msg: &str) {
        self.done += 1;
        match &self.bar {
            Some(bar) => {
                bar.set_message(msg.to_string());
                bar.inc(1);
            }
            None if self.done >= self.next_line || self.done == self.len => {
                // About ten lines per loop, plus the last one.
                self.next_line = self.done + (self.len / 10).max(1);
                let secs = self.start.elapsed().as_secs_f64();
                let eta = secs / self.done as f64 * (self.len - self.done.min(self.len)) as f64;
                eprintln!(
                    "{} {}/{} {msg} ({secs:.0} s, eta {eta:.0} s)",
                    self.label, self.done, self.len
                );
            }
            None => {}
        }
    }

    /// Print a line above the bar (or as a plain line off a terminal).
    pub fn println(&self, line: &str) {
        match &self.bar {
            Some(bar) => bar.println(line),
            None => eprintln!("{line}"),
        }
    }

    /// Close the display, leaving `msg` as its last word.
    pub fn finish(self, msg: &str) {
        match self.bar {
            Some(bar) => bar.finish_with_message(msg.to_string()),
            None => eprintln!(
                "{} done: {msg} ({:.0} s)",
                self.label,
                self.start.elapsed().as_secs_f64()
            ),
        }
    }
}

impl LoopReport for Progress {
    fn inc(&mut self, msg: &str) {
        Progress::inc(self, msg);
    }

    fn line(&self, text: &str) {
        self.println(text);
    }

    fn finish(self: Box<Self>, msg: &str) {
        Progress::finish(*self, msg);
    }
}

/// A run's lines on stderr and its loops as [`Progress`] displays.
pub struct Stderr;

impl Reporter for Stderr {
    fn line(&self, text: &str) {
        eprintln!("{text}");
    }

    fn progress(&self, label: &str, len: u64) -> Box<dyn LoopReport> {
        Box::new(Progress::new(label, len))
    }
}
