//! Integration test modules.

pub mod common;
pub mod hybrid_astar;
