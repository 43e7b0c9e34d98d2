//! Integration test modules.

pub mod common;
pub mod valley;
