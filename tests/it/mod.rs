//! Integration test modules.

pub mod baselines;
pub mod common;
