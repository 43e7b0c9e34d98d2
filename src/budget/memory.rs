//! The memory budget: an estimate of a `plan` call's peak memory from the sizes known before
//! the workspace is built (the DEM read, the workspace frame or corridor window, the detector,
//! the planner's expansion budget), compared with a budget (`--max-memory`, by default a
//! fraction of the machine's available memory) so that a run too large for the machine is
//! refused early, with the numbers, instead of being killed or swapping for minutes.
//!
//! # Model
//! The estimate is the largest of the pipeline's stages, each a sum of what is alive then:
//!
//! | stage | alive |
//! |---|---|
//! | building the workspace | the DEM, two copies of the source window (void filling, the source kept for the checker), a masked copy of the DEM (implausible values), the output grid, the resampling lattice |
//! | valley detection | the DEM, the source window, the workspace, the detector's rasters |
//! | planning | the DEM, the source window, the workspace, the valley map, the 2D cost-to-go and its temporaries, the altitude guide, the search (per expansion) |
//!
//! with bytes per cell measured on the release build (`docs/ROBUSTNESS.md`, "Budgets") and
//! rounded up, plus a fixed part (code, thread stacks, allocator). The tests check that the
//! estimate is at least the peak resident memory measured on the scenario pairs
//! (`tests/it/budget.rs`).

use serde::Serialize;

use crate::valley::Method;

/// Fixed part (bytes): code, thread stacks, allocator arenas, fonts, small tables.
pub const FIXED_BYTES: u64 = 96 << 20;

/// Bytes per DEM cell kept while the workspace is built (the DEM as read, `f32`, and a masked
/// copy when it holds implausible values).
pub const DEM_BYTES_PER_CELL: u64 = 8;

/// Bytes per source-window cell: the void-filled copy the workspace is resampled from and the
/// source kept for the flyability checker (`f32` each).
pub const WINDOW_BYTES_PER_CELL: u64 = 8;

/// Bytes per workspace cell alive while it is built: the output grid (`f32`), the resampling
/// lattice and a band of the envelope.
pub const BUILD_BYTES_PER_CELL: u64 = 6;

/// Bytes per workspace cell of the workspace itself (`f32` elevations).
pub const TERRAIN_BYTES_PER_CELL: u64 = 4;

/// Bytes per workspace cell of the valley map (mask, score, distance raster, valley points and
/// their kd-tree for the valley cells).
pub const VALLEY_MAP_BYTES_PER_CELL: u64 = 12;

/// Bytes per workspace cell of the 2D cost-to-go and the search's per-cell tables at their
/// peak: per-metre bound `f32` 4, labels `f32` 4, pass field `u16` 2, chord bounds 1, settled
/// bits, and the largest temporaries of the construction (the pass flood's buckets, ≤ 4),
/// rounded up.
pub const COST_TO_GO_BYTES_PER_CELL: u64 = 16;

/// Bytes per expansion of the Hybrid A* search (nodes, the closed/open key map, the heap),
/// for the planner's expansion budget.
pub const SEARCH_BYTES_PER_EXPANSION: u64 = 160;

/// Bytes per workspace cell of a valley detector's temporaries at their peak.
pub fn detector_bytes_per_cell(method: Method) -> u64 {
    match method {
        // Smoothing rows and columns (f64 each), then the smoothed surface (f64) and the
        // principal curvatures (16 bytes per cell).
        Method::Curvature => 28,
        // Per-cell obstruction scores over the headings, and the mask.
        Method::Obstruction => 24,
        // Priority-Flood (filled surface, queue), D8 receivers, flow accumulation.
        Method::Flow => 40,
        // The three in turn, their masks kept.
        Method::Combined => 48,
    }
}

/// What the estimate is made from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MemoryInputs {
    /// Cells of the DEM as read (all of it is in memory).
    pub dem_cells: u64,
    /// Cells of the source window the workspace is built from (at most `dem_cells`).
    pub window_cells: u64,
    /// Cells of the workspace (the corridor's, or the whole frame's).
    pub workspace_cells: u64,
    /// The valley detector.
    pub method: Method,
    /// The planner's expansion budget (Hybrid A* search memory grows with it).
    pub max_expansions: u64,
    /// Threats: each adds a masking field of `f32` per cell (and the cost-to-go an exposure
    /// floor of `f64` per cell when there is any).
    pub threats: u64,
}

/// The estimate: the peak and the stage where it is reached.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MemoryEstimate {
    /// Estimated peak (bytes).
    pub peak_bytes: u64,
    /// The stage of the peak.
    pub peak_stage: &'static str,
    /// Every stage's estimate (bytes), in pipeline order.
    pub stages: Vec<(&'static str, u64)>,
    /// The inputs.
    pub inputs: MemoryInputs,
}

/// Estimates the peak memory of planning with `inputs` (see the [module docs](self)).
/// Saturating arithmetic: absurd sizes give `u64::MAX`, never an overflow.
pub fn estimate_peak(inputs: &MemoryInputs) -> MemoryEstimate {
    let n = inputs.workspace_cells;
    let per = |cells: u64, b: u64| cells.saturating_mul(b);
    let dem = per(inputs.dem_cells, DEM_BYTES_PER_CELL);
    let window = per(inputs.window_cells, WINDOW_BYTES_PER_CELL);
    let terrain = per(n, TERRAIN_BYTES_PER_CELL);
    // A masking field per threat (f32), and the cost-to-go's exposure floor (f64).
    let threats = if inputs.threats == 0 {
        0
    } else {
        per(n, 4u64.saturating_mul(inputs.threats).saturating_add(8))
    };
    let sum = |parts: &[u64]| parts.iter().fold(FIXED_BYTES, |a, &b| a.saturating_add(b));
    let build = sum(&[dem, window, per(n, BUILD_BYTES_PER_CELL)]);
    let detect = sum(&[
        dem,
        window,
        terrain,
        per(n, detector_bytes_per_cell(inputs.method)),
    ]);
    let plan = sum(&[
        dem,
        window,
        terrain,
        threats,
        per(n, VALLEY_MAP_BYTES_PER_CELL),
        per(n, COST_TO_GO_BYTES_PER_CELL),
        per(inputs.max_expansions, SEARCH_BYTES_PER_EXPANSION),
    ]);
    let stages = vec![
        ("building the workspace", build),
        ("valley detection", detect),
        ("planning", plan),
    ];
    let (peak_stage, peak_bytes) = stages
        .iter()
        .copied()
        .max_by_key(|s| s.1)
        .expect("three stages");
    MemoryEstimate {
        peak_bytes,
        peak_stage,
        stages,
        inputs: *inputs,
    }
}

/// Parses a size such as `8G`, `500M`, `1.5GiB`, `2048` (bytes): suffixes K, M, G, T (powers
/// of 1024, with or without `i`/`B`), case-insensitive.
pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let lower = t.to_ascii_lowercase();
    let stripped = lower
        .strip_suffix("ib")
        .or_else(|| lower.strip_suffix('b'))
        .unwrap_or(&lower);
    let (num, mult) = match stripped.chars().last() {
        Some('k') => (&stripped[..stripped.len() - 1], 1u64 << 10),
        Some('m') => (&stripped[..stripped.len() - 1], 1 << 20),
        Some('g') => (&stripped[..stripped.len() - 1], 1 << 30),
        Some('t') => (&stripped[..stripped.len() - 1], 1 << 40),
        _ => (stripped, 1),
    };
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a size (e.g. 8G, 500M, 1.5GiB)"))?;
    let bytes = v * mult as f64;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < 2f64.powi(63)) {
        return Err(format!(
            "'{s}' is not a usable size: it must be at least one byte and finite"
        ));
    }
    Ok(bytes as u64)
}

/// Formats bytes for messages: `1.23 GiB`, `456.0 MiB`, `789 B`.
pub fn format_bytes(b: u64) -> String {
    let f = b as f64;
    if b >= 1 << 30 {
        format!("{:.2} GiB", f / (1u64 << 30) as f64)
    } else if b >= 1 << 20 {
        format!("{:.1} MiB", f / (1u64 << 20) as f64)
    } else if b >= 1 << 10 {
        format!("{:.1} KiB", f / 1024.0)
    } else {
        format!("{b} B")
    }
}

/// The machine's available memory (bytes): `MemAvailable` of `/proc/meminfo` (Linux); `None`
/// when it cannot be read.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    parse_meminfo(&text)
}

/// `MemAvailable` (else `MemFree`) of a `/proc/meminfo` text, in bytes.
pub fn parse_meminfo(text: &str) -> Option<u64> {
    let field = |name: &str| {
        text.lines().find_map(|l| {
            let rest = l.strip_prefix(name)?.strip_prefix(':')?;
            let mut parts = rest.split_whitespace();
            let v: u64 = parts.next()?.parse().ok()?;
            let unit = match parts.next() {
                Some("kB") | Some("KB") | Some("kb") => 1024,
                None => 1,
                Some(_) => return None,
            };
            v.checked_mul(unit)
        })
    };
    field("MemAvailable").or_else(|| field("MemFree"))
}

/// Fallback budget when the available memory cannot be read: 4 GiB.
pub const FALLBACK_BUDGET: u64 = 4 << 30;

/// The default memory budget: 80 % of the available memory, else [`FALLBACK_BUDGET`].
pub fn default_budget() -> u64 {
    match available_memory() {
        Some(a) => a / 5 * 4,
        None => FALLBACK_BUDGET,
    }
}

/// Checks `estimate` against `budget_bytes`: the error names the estimate, the budget, the
/// workspace cells and the stage of the peak.
pub fn check(estimate: &MemoryEstimate, budget_bytes: u64) -> Result<(), String> {
    if estimate.peak_bytes <= budget_bytes {
        return Ok(());
    }
    Err(format!(
        "estimated peak memory {} ({} bytes, in {}) exceeds the memory budget of {} ({} \
         bytes) for a workspace of {} cells from a DEM of {} cells",
        format_bytes(estimate.peak_bytes),
        estimate.peak_bytes,
        estimate.peak_stage,
        format_bytes(budget_bytes),
        budget_bytes,
        estimate.inputs.workspace_cells,
        estimate.inputs.dem_cells,
    ))
}

/// The largest workspace (cells) whose estimate with `inputs`' other sizes stays within
/// `budget_bytes` (0 when even an empty workspace does not fit).
pub fn max_workspace_cells(inputs: &MemoryInputs, budget_bytes: u64) -> u64 {
    let fits = |n: u64| {
        estimate_peak(&MemoryInputs {
            workspace_cells: n,
            ..*inputs
        })
        .peak_bytes
            <= budget_bytes
    };
    if !fits(0) {
        return 0;
    }
    // The estimate grows with the cells: bisection.
    let (mut lo, mut hi) = (0u64, 1u64 << 50);
    while lo < hi {
        let mid = lo + (hi - lo).div_ceil(2);
        if fits(mid) { lo = mid } else { hi = mid - 1 }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("8G").unwrap(), 8 << 30);
        assert_eq!(parse_size("500M").unwrap(), 500 << 20);
        assert_eq!(parse_size("1.5GiB").unwrap(), 3 << 29);
        assert_eq!(parse_size("2048").unwrap(), 2048);
        assert_eq!(parse_size("64kb").unwrap(), 64 << 10);
        assert_eq!(parse_size(" 1T ").unwrap(), 1 << 40);
        for bad in ["", "G", "-1G", "0", "abc", "1e400", "NaNG", "1Q"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn meminfo_parses() {
        let t =
            "MemTotal:       24000000 kB\nMemFree:         1000 kB\nMemAvailable:   20000000 kB\n";
        assert_eq!(parse_meminfo(t), Some(20_000_000 * 1024));
        assert_eq!(parse_meminfo("MemFree: 5 kB\n"), Some(5 * 1024));
        assert_eq!(parse_meminfo("nothing"), None);
        assert!(default_budget() > 0);
    }

    #[test]
    fn estimate_grows_with_cells_and_saturates() {
        let base = MemoryInputs {
            dem_cells: 1_442_401,
            window_cells: 1_442_401,
            workspace_cells: 1_000_000,
            method: Method::Curvature,
            max_expansions: 5_000_000,
            threats: 0,
        };
        let a = estimate_peak(&base);
        let b = estimate_peak(&MemoryInputs {
            workspace_cells: 10_000_000,
            ..base
        });
        assert!(b.peak_bytes > a.peak_bytes);
        assert_eq!(a.stages.len(), 3);
        let huge = estimate_peak(&MemoryInputs {
            workspace_cells: u64::MAX,
            ..base
        });
        assert_eq!(huge.peak_bytes, u64::MAX);
        let msg = check(&b, 1 << 20).unwrap_err();
        assert!(
            msg.contains("10000000 cells") && msg.contains("1.0 MiB"),
            "{msg}"
        );
        assert!(check(&a, u64::MAX).is_ok());
        let budget = 8u64 << 30;
        let m = max_workspace_cells(&base, budget);
        let at = |n| {
            estimate_peak(&MemoryInputs {
                workspace_cells: n,
                ..base
            })
            .peak_bytes
        };
        assert!(at(m) <= budget && at(m + 1) > budget, "{m}");
        assert_eq!(max_workspace_cells(&base, 1), 0);
        assert_eq!(format_bytes(512), "512 B");
    }
}
