//! Fuzz target: the Npz reader on arbitrary bytes (Ok or a clean error, never a panic).
#![no_main]

use libfuzzer_sys::fuzz_target;
use thalweg::dem::DemFormat;

fuzz_target!(|data: &[u8]| {
    let _ = thalweg::fuzzing::read_dem(DemFormat::Npz, "dem.npz", data);
});
