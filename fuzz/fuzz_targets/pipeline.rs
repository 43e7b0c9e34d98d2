//! Fuzz target: the whole pipeline, bytes → DEM (format from the first byte's choice of file
//! name, then the magic bytes) → workspace → valleys → Hybrid A* on a small crop.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Names steer the extension-based detection (hgt has no magic bytes).
    let name = match data.first().map(|b| b % 4) {
        Some(0) => "dem.tif",
        Some(1) => "N46E008.hgt",
        Some(2) => "dem.asc",
        _ => "dem.npz",
    };
    let _ = thalweg::fuzzing::pipeline(name, data);
});
