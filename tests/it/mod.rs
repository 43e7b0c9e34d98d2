//! Integration test modules.

pub mod common;
pub mod experiment;
pub mod export;
