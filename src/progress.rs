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

/// Runs `side` on a second thread while `main` runs on this one, and returns both results:
/// for independent preprocessing steps (each result is the same as when run alone, whatever
/// the timing). `main` gets `progress` (with its phases, advances and cancellation); `side`
/// gets a [`Progress`] that is cancelled once `progress` is (checked while `main` runs and
/// while waiting for `side`), or once `main` has failed; its notes are forwarded to `progress`
/// after it ends. The wait for `side` after `main` is the phase `waiting`.
pub(crate) fn beside<A, E, B: Send>(
    progress: &mut dyn Progress,
    waiting: &str,
    side: impl FnOnce(&mut dyn Progress) -> B + Send,
    main: impl FnOnce(&mut dyn Progress) -> Result<A, E>,
) -> (Result<A, E>, B) {
    use std::sync::atomic::{AtomicBool, Ordering};
    let flag = AtomicBool::new(false);
    std::thread::scope(|s| {
        let handle = s.spawn(|| {
            let mut p = Side {
                flag: &flag,
                notes: Vec::new(),
            };
            let r = side(&mut p);
            (r, p.notes)
        });
        let a = main(&mut Watch {
            inner: &mut *progress,
            flag: &flag,
        });
        if a.is_err() {
            flag.store(true, Ordering::Relaxed);
        }
        if !handle.is_finished() {
            progress.start(waiting, 0);
            while !handle.is_finished() {
                if progress.is_cancelled() {
                    flag.store(true, Ordering::Relaxed);
                }
                std::thread::sleep(std::time::Duration::from_micros(200));
            }
            progress.finish();
        }
        let (b, notes) = match handle.join() {
            Ok(v) => v,
            Err(panic) => std::panic::resume_unwind(panic),
        };
        for n in notes {
            progress.note(&n);
        }
        (a, b)
    })
}

/// The [`Progress`] of [`beside`]'s second thread.
struct Side<'a> {
    flag: &'a std::sync::atomic::AtomicBool,
    notes: Vec<String>,
}

impl Progress for Side<'_> {
    fn note(&mut self, message: &str) {
        self.notes.push(message.to_string());
    }
    fn is_cancelled(&self) -> bool {
        self.flag.load(std::sync::atomic::Ordering::Relaxed)
    }
}

/// The caller's [`Progress`] in [`beside`]: forwards everything and raises the flag once the
/// caller's progress reports cancellation.
struct Watch<'a> {
    inner: &'a mut dyn Progress,
    flag: &'a std::sync::atomic::AtomicBool,
}

impl Progress for Watch<'_> {
    fn start(&mut self, phase: &str, total: u64) {
        self.inner.start(phase, total);
    }
    fn advance(&mut self, n: u64) {
        self.inner.advance(n);
    }
    fn finish(&mut self) {
        self.inner.finish();
    }
    fn note(&mut self, message: &str) {
        self.inner.note(message);
    }
    fn is_cancelled(&self) -> bool {
        let c = self.inner.is_cancelled();
        if c {
            self.flag.store(true, std::sync::atomic::Ordering::Relaxed);
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cancelled after `after` checks.
    struct CancelAfter {
        checks: std::cell::Cell<usize>,
        after: usize,
        notes: Vec<String>,
    }

    impl Progress for CancelAfter {
        fn note(&mut self, message: &str) {
            self.notes.push(message.to_string());
        }
        fn is_cancelled(&self) -> bool {
            self.checks.set(self.checks.get() + 1);
            self.checks.get() > self.after
        }
    }

    #[test]
    fn beside_returns_both_results_and_forwards_the_side_notes() {
        let mut p = NoteCollector::default();
        let (a, b) = beside(
            &mut p,
            "waiting",
            |side| {
                side.note("from the side");
                (0..1000u64).sum::<u64>()
            },
            |main| {
                main.note("from main");
                Ok::<_, ()>(7)
            },
        );
        assert_eq!((a, b), (Ok(7), 499_500));
        assert_eq!(p.notes, ["from main", "from the side"]);
    }

    #[test]
    fn beside_cancels_the_side_when_the_caller_is_cancelled_or_main_fails() {
        // The side runs until cancelled; the caller's progress cancels after a few checks.
        let spin = |side: &mut dyn Progress| {
            let t0 = std::time::Instant::now();
            while !side.is_cancelled() {
                assert!(t0.elapsed().as_secs() < 20, "the side was never cancelled");
                std::thread::yield_now();
            }
            true
        };
        let mut p = CancelAfter {
            checks: std::cell::Cell::new(0),
            after: 3,
            notes: Vec::new(),
        };
        let (a, b) = beside(&mut p, "waiting", spin, |_| Ok::<_, ()>(1));
        assert_eq!((a, b), (Ok(1), true));
        // Main fails: the side is stopped even though the caller is not cancelled.
        let mut q = NoteCollector::default();
        let (a, b) = beside(&mut q, "waiting", spin, |_| Err::<u8, _>("no"));
        assert_eq!((a, b), (Err("no"), true));
    }
}
