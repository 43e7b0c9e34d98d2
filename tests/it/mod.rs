//! Integration test modules.

pub mod airspace;
pub mod baselines;
pub mod budget;
pub mod common;
pub mod dem;
pub mod demo;
pub mod experiment;
pub mod export;
pub mod holds;
pub mod hybrid_astar;
pub mod legs;
pub mod masking;
pub mod masking_corridor;
pub mod mission;
pub mod optimize;
pub mod regions;
pub mod render;
pub mod robust;
pub mod serve;
pub mod sources;
pub mod terrain;
pub mod trust;
pub mod valley;
pub mod vertical;
pub mod visibility;
