//! Budgets for a whole call (issue 10, item 10): a wall-clock [`Deadline`] that every stage of
//! a pipeline honours, and a memory budget checked against an estimate of the peak before a
//! workspace is built ([`memory`]).
//!
//! # Time
//! [`crate::plan::Budget::max_time_s`] bounds one planner call (its preprocessing, search and
//! optimiser). To bound a whole pipeline — DEM read, resampling and envelope, valley detection,
//! cost-to-go, altitude guide, search, optimiser — wrap the caller's [`Progress`] in a
//! [`Timed`]: its [`Progress::is_cancelled`] turns true once the deadline has passed, and every
//! long loop of the library checks it at coarse granularity (every 64 rows of a raster kernel,
//! 65,536 settled cells of a Dijkstra, 256 search expansions), so the check costs nothing
//! measurable. Give the planner [`Deadline::planner_budget_s`] as its `max_time_s`: it ends a
//! little before the deadline (by [`Deadline::reserve_s`]), so an anytime search stops on its
//! own with its incumbent route rather than being cancelled, and the route is still checked
//! within the budget. [`Timed::timeout`] names the stage that was running when time ran out.

pub mod memory;

use std::time::Instant;

use serde::Serialize;

use crate::progress::Progress;

/// Largest time budget accepted (s): one year; beyond, `Instant` arithmetic is not worth the
/// risk and the number is surely a typo.
pub const MAX_TIME_S: f64 = 365.0 * 86_400.0;

/// A wall-clock deadline: a start instant and a budget in seconds. `Copy`, so closures and
/// stages can each hold one.
#[derive(Debug, Clone, Copy)]
pub struct Deadline {
    start: Instant,
    budget_s: f64,
}

impl Deadline {
    /// A deadline `budget_s` seconds from now. The budget must be finite and in
    /// `(0, MAX_TIME_S]`; the error names the number.
    pub fn new(budget_s: f64) -> Result<Self, String> {
        Self::starting_at(Instant::now(), budget_s)
    }

    /// A deadline `budget_s` seconds after `start`.
    pub fn starting_at(start: Instant, budget_s: f64) -> Result<Self, String> {
        if !(budget_s.is_finite() && budget_s > 0.0 && budget_s <= MAX_TIME_S) {
            return Err(format!(
                "the time budget must be a number of seconds in (0, {MAX_TIME_S}], got {budget_s}"
            ));
        }
        Ok(Self { start, budget_s })
    }

    /// The budget (s).
    pub fn budget_s(&self) -> f64 {
        self.budget_s
    }

    /// Seconds since the start.
    pub fn elapsed_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Seconds left (0 once expired).
    pub fn remaining_s(&self) -> f64 {
        (self.budget_s - self.elapsed_s()).max(0.0)
    }

    /// True once the budget is spent.
    pub fn expired(&self) -> bool {
        self.elapsed_s() > self.budget_s
    }

    /// The time kept back from a planner for the work after it (route optimiser, checks):
    /// 5 % of the budget, at most 1 s.
    pub fn reserve_s(&self) -> f64 {
        (0.05 * self.budget_s).min(1.0)
    }

    /// The `max_time_s` to give a planner started now: the time left minus
    /// [`Deadline::reserve_s`], at least 1 ms (a planner needs a positive budget; with less
    /// it stops at its first check).
    pub fn planner_budget_s(&self) -> f64 {
        (self.remaining_s() - self.reserve_s()).max(1e-3)
    }

    /// True when a planner started now would get no real time: the time left is within the
    /// reserve (a planner that ran out of time then stopped because of this deadline).
    pub fn planner_time_spent(&self) -> bool {
        self.remaining_s() <= self.reserve_s()
    }
}

/// Where the time ran out: the budget, the time spent and the stage that was running.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Timeout {
    /// The budget (s).
    pub budget_s: f64,
    /// Time spent when it was reported (s).
    pub elapsed_s: f64,
    /// The stage running then: the caller's stage ([`Timed::set_stage`]), with the library's
    /// phase inside it (the last [`Progress::start`]) in parentheses when there was one.
    pub stage: String,
}

impl std::fmt::Display for Timeout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the time budget of {} s ran out during {} (after {:.2} s)",
            self.budget_s, self.stage, self.elapsed_s
        )
    }
}

/// A [`Progress`] with a [`Deadline`]: forwards everything to `inner` and reports
/// cancellation once the deadline has passed (or when `inner` asks to stop). It remembers the
/// stage and phase running, for [`Timed::timeout`].
#[derive(Debug)]
pub struct Timed<P> {
    inner: P,
    deadline: Deadline,
    stage: String,
    phase: String,
    /// Wall time spent per stage (and phase), in first-seen order: see [`Timed::timings`].
    spent: Vec<(String, f64)>,
    /// When the running stage or phase began (s since the deadline's start).
    since_s: f64,
    /// Whether `phase` is running (started and not finished); a finished phase still names
    /// the place of a timeout, but no longer gets the time.
    in_phase: bool,
}

impl<P: Progress> Timed<P> {
    /// Wraps `inner` with `deadline`.
    pub fn new(inner: P, deadline: Deadline) -> Self {
        Self {
            inner,
            deadline,
            stage: "the call".into(),
            phase: String::new(),
            spent: Vec::new(),
            since_s: 0.0,
            in_phase: false,
        }
    }

    /// Charges the time since the last change to the stage and phase running, and starts
    /// the next interval. The labels are few (stages and phases are fixed by the code), so
    /// the list stays short and a linear search is fine.
    fn charge(&mut self) {
        let now = self.deadline.elapsed_s();
        let label = if self.in_phase {
            self.stage()
        } else {
            self.stage.clone()
        };
        let dt = (now - self.since_s).max(0.0);
        self.since_s = now;
        match self.spent.iter_mut().find(|(l, _)| *l == label) {
            Some((_, s)) => *s += dt,
            None => self.spent.push((label, dt)),
        }
    }

    /// Wall time per stage and phase so far, in the order first entered: a stage's own time
    /// (outside its phases) is under its name, a phase's under "stage (phase)". The running
    /// stage is charged up to now. The times add up to the call's elapsed time.
    pub fn timings(&mut self) -> Vec<(String, f64)> {
        self.charge();
        self.spent.clone()
    }

    /// The deadline.
    pub fn deadline(&self) -> Deadline {
        self.deadline
    }

    /// Names the stage the caller enters (e.g. `"valley detection"`); the library's phases
    /// inside it are recorded by [`Progress::start`].
    pub fn set_stage(&mut self, stage: &str) {
        self.charge();
        self.stage = stage.to_string();
        self.phase.clear();
        self.in_phase = false;
    }

    /// The stage and phase now running, e.g. `"valley detection (smoothing (rows))"`.
    pub fn stage(&self) -> String {
        if self.phase.is_empty() {
            self.stage.clone()
        } else {
            format!("{} ({})", self.stage, self.phase)
        }
    }

    /// True once the deadline has passed.
    pub fn expired(&self) -> bool {
        self.deadline.expired()
    }

    /// The budget, the time spent and the stage running now.
    pub fn timeout(&self) -> Timeout {
        Timeout {
            budget_s: self.deadline.budget_s(),
            elapsed_s: self.deadline.elapsed_s(),
            stage: self.stage(),
        }
    }

    /// The wrapped progress.
    pub fn inner(&mut self) -> &mut P {
        &mut self.inner
    }
}

impl<P: Progress> Progress for Timed<P> {
    fn start(&mut self, phase: &str, total: u64) {
        self.charge();
        self.phase = phase.to_string();
        self.in_phase = true;
        self.inner.start(phase, total);
    }

    fn advance(&mut self, n: u64) {
        self.inner.advance(n);
    }

    fn finish(&mut self) {
        if self.in_phase {
            self.charge();
            self.in_phase = false;
        }
        self.inner.finish();
    }

    fn note(&mut self, message: &str) {
        self.inner.note(message);
    }

    fn is_cancelled(&self) -> bool {
        self.deadline.expired() || self.inner.is_cancelled()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::NoteCollector;

    #[test]
    fn deadline_rejects_bad_budgets() {
        for b in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e300] {
            assert!(Deadline::new(b).is_err(), "{b}");
        }
        let d = Deadline::new(10.0).unwrap();
        assert!(!d.expired());
        assert!(d.remaining_s() <= 10.0 && d.remaining_s() > 9.0);
        assert!((d.reserve_s() - 0.5).abs() < 1e-12);
        assert!(d.planner_budget_s() < d.remaining_s());
        assert!(!d.planner_time_spent());
        assert!((Deadline::new(1000.0).unwrap().reserve_s() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn timed_cancels_after_the_deadline_and_names_the_stage() {
        let start = Instant::now() - std::time::Duration::from_secs(2);
        let mut t = Timed::new(
            NoteCollector::default(),
            Deadline::starting_at(start, 1.0).unwrap(),
        );
        t.set_stage("valley detection");
        t.start("smoothing (rows)", 10);
        t.note("hello");
        assert!(t.is_cancelled());
        assert!(t.deadline().planner_time_spent());
        assert_eq!(t.deadline().planner_budget_s(), 1e-3);
        let to = t.timeout();
        assert_eq!(to.stage, "valley detection (smoothing (rows))");
        assert!(to.elapsed_s >= 2.0);
        let msg = to.to_string();
        assert!(msg.contains("time budget of 1 s") && msg.contains("valley detection"));
        assert_eq!(t.inner().notes, vec!["hello".to_string()]);
        t.set_stage("planning");
        assert_eq!(t.stage(), "planning");

        let fresh = Timed::new(NoteCollector::default(), Deadline::new(60.0).unwrap());
        assert!(!fresh.is_cancelled());
    }

    #[test]
    fn timed_charges_stages_and_phases_and_adds_up() {
        let mut t = Timed::new(NoteCollector::default(), Deadline::new(60.0).unwrap());
        let nap = || std::thread::sleep(std::time::Duration::from_millis(5));
        t.set_stage("reading");
        nap();
        t.set_stage("planning");
        t.start("search", 0);
        nap();
        t.finish();
        nap();
        t.start("search", 0);
        nap();
        t.finish();
        t.set_stage("writing");
        let spent = t.timings();
        let labels: Vec<&str> = spent.iter().map(|(l, _)| l.as_str()).collect();
        assert_eq!(
            labels,
            [
                "the call",
                "reading",
                "planning",
                "planning (search)",
                "writing"
            ]
        );
        let get = |l: &str| spent.iter().find(|(x, _)| x == l).unwrap().1;
        assert!(get("reading") >= 0.005);
        // Both intervals of the phase add up under one label.
        assert!(get("planning (search)") >= 0.010);
        assert!(get("planning") >= 0.005);
        let total: f64 = spent.iter().map(|(_, s)| s).sum();
        assert!((total - t.deadline().elapsed_s()).abs() < 0.005, "{total}");
        // A finished phase still names the place of a timeout.
        t.start("checks", 0);
        t.finish();
        assert_eq!(t.stage(), "writing (checks)");
    }
}
