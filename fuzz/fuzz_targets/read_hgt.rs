//! Fuzz target: the SRTM .hgt reader. Inputs of other sizes exercise the size checks; an input
//! starting with a zero byte is repeated to a full 1201 x 1201 tile (the only sizes the format
//! has), so the sample decoding and voids are fuzzed too.
#![no_main]

use libfuzzer_sys::fuzz_target;
use thalweg::dem::DemFormat;

const TILE: usize = 1201 * 1201 * 2;

fuzz_target!(|data: &[u8]| {
    match data.split_first() {
        Some((0, rest)) if !rest.is_empty() => {
            let tile: Vec<u8> = rest.iter().copied().cycle().take(TILE).collect();
            let _ = thalweg::fuzzing::read_dem(DemFormat::Hgt, "S33W070.hgt", &tile);
        }
        _ => {
            let _ = thalweg::fuzzing::read_dem(DemFormat::Hgt, "N46E008.hgt", data);
        }
    }
});
