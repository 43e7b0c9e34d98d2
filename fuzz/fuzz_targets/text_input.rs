//! Fuzz target: the user's text inputs other than DEMs (mission files, no-fly and threat
//! GeoJSON, GDAL VRTs, `--threat`/`--departure` specs, aircraft files), each parsed and, where
//! it parses, used on a small synthetic workspace (`thalweg::fuzzing::text_input`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = thalweg::fuzzing::text_input(data);
});
