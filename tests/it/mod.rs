//! Integration test modules.

pub mod common;
pub mod dem;
pub mod experiment;
pub mod export;
pub mod render;
