//! What a training or evaluation run tells its user as it goes: lines (the header, each epoch's
//! results, warnings and notices) and the progress of its loops (an epoch's steps, an
//! evaluation's batches). The library only sends them to a [`Reporter`]; the binary shows them
//! (the `pano` binary: an indicatif bar on a terminal, plain lines on stderr elsewhere).

/// Where a run sends what it has to tell.
pub trait Reporter {
    /// A line for the user: the run's header, an epoch's results, a warning, a notice.
    fn line(&self, text: &str);

    /// The start of a loop of `len` units of work named `label` (`epoch 3/40`, `eval`).
    fn progress(&self, label: &str, len: u64) -> Box<dyn LoopReport>;
}

/// The progress of one loop of a run.
pub trait LoopReport {
    /// One more unit done; `msg` (e.g. the current loss) goes beside the count.
    fn inc(&mut self, msg: &str);

    /// A line for the user while the loop runs (a skipped step, the time estimate).
    fn line(&self, text: &str);

    /// The loop is done; `msg` (e.g. the epoch's mean loss) is its last word.
    fn finish(self: Box<Self>, msg: &str);
}

/// A reporter that drops everything, for runs that nobody watches ([`crate::run::train`] in
/// tests and programs that only want the result).
pub struct Quiet;

impl Reporter for Quiet {
    fn line(&self, _: &str) {}

    fn progress(&self, _: &str, _: u64) -> Box<dyn LoopReport> {
        Box::new(Quiet)
    }
}

impl LoopReport for Quiet {
    fn inc(&mut self, _: &str) {}

    fn line(&self, _: &str) {}

    fn finish(self: Box<Self>, _: &str) {}
}
