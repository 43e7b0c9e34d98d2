//! Scenario files, the run matrix of `thalweg compare`, and comparison tables.
//!
//! - [`scenario`]: the TOML scenario format ([`Scenario`]) and its conversion to
//!   [`crate::plan::Problem`]s.
//! - [`runner`]: every planner (trait objects) on every problem, repeated, with medians.
//! - [`table`]: the paper-style tables as Markdown, CSV and JSON.
//! - [`demo`]: the whole pipeline on the embedded synthetic terrain (`thalweg demo`).

pub mod demo;
pub mod runner;
pub mod scenario;
pub mod table;

pub use runner::{NamedProblem, Outcome, PairResult, PlannerRun, RunError, run_matrix, run_pair};
pub use scenario::{CropSpec, LatLon, PairSpec, Scenario, ScenarioError, WorkspaceSpec};
pub use table::{PairTable, Row, Summary};
