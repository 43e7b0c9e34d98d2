//! Progress reporting and cancellation for long work. Library code never prints: it calls a
//! [`Progress`]; the CLI adapts it to a terminal progress bar.

/// Receives progress from long-running library work. Every method has a no-op default.
pub trait Progress {
    /// A new phase starts, with `total` units of work (0 when unknown).
    fn start(&mut self, _phase: &str, _total: u64) {}
    /// `n` more units of the current phase are done.
    fn advance(&mut self, _n: u64) {}
    /// The current phase has finished.
    fn finish(&mut self) {}
    /// A note for the user (a warning or a count worth knowing).
    fn note(&mut self, _message: &str) {}
    /// Checked now and then by long loops; `true` stops the work with a `Cancelled` outcome.
    fn is_cancelled(&self) -> bool {
        false
    }
}

/// A [`Progress`] that ignores everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoProgress;

impl Progress for NoProgress {}

/// A [`Progress`] that keeps the notes it was given (handy in tests and for reports).
#[derive(Debug, Default, Clone)]
pub struct NoteCollector {
    /// Notes in the order they arrived.
    pub notes: Vec<String>,
}

impl Progress for NoteCollector {
    fn note(&mut self, message: &str) {
        self.notes.push(message.to_string());
    }
}
