//! Hydrological thalweg reference (not in the paper; for validation and as an option).
//!
//! # Method
//! 1. **Depression filling** by Priority-Flood+ε (Barnes, Lehman & Mulla 2014, "Priority-Flood:
//!    An optimal depression-filling and watershed-labeling algorithm for digital elevation
//!    models", Algorithm 3 with the plain-queue "pit" speed-up of their Algorithm 4/5): seeds are
//!    the outlets; cells are visited from the lowest seed inwards; a cell not higher than the cell
//!    that reached it is raised to the next representable `f64` above it (ε = one ulp), so every
//!    filled cell has a strictly lower neighbour and D8 directions exist everywhere, flats
//!    included (they drain towards the point they were entered from). Works in `f64` on a copy;
//!    the terrain is not changed.
//! 2. **D8 flow directions** (O'Callaghan & Mark 1984): each cell drains to the neighbour with
//!    the steepest descent `(z − z_n) / distance` on the filled surface (first in N, NE, E, …
//!    order on ties, so the result is deterministic).
//! 3. **Flow accumulation** in topological order (donor counts, then a queue; O(n)): the
//!    contributing area of a cell is its own area plus that of all cells draining through it.
//! 4. **Thalweg cells**: contributing area ≥ `min_area_km2`, except cells inside a flat (all 8
//!    neighbours at exactly the same original elevation: sea, lakes), whose ε-drainage lines
//!    are arbitrary. Score = contributing area (km²).
//!
//! # Outlets, no-fly cells, edges
//! Border cells and cells next to a no-fly (`NaN`) cell are **outlets**: water reaching the map
//! edge or a void leaves the map there (we cannot know where it goes). No-fly cells themselves
//! are barriers: they carry no flow and are never thalweg cells. Flats inside the map are
//! drained by the ε-gradient, which is correct topologically but puts the flow line of a large
//! flat (a lake, the sea) along arbitrary straight paths; hence the flat-interior rule of step 4
//! (large flats are better masked as no-fly first). A map that is flat everywhere is reported as having no valleys by
//! [`super::detect()`].
//!
//! Memory: about 25 bytes per cell. Filling is O(n log n) in the worst case (the heap); the rest
//! is O(n). Serial (the flood order is inherently sequential) except the D8 pass (rayon rows).

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::ValleyError;
use super::detect::{Detection, par_rows};
use crate::grid::Grid;
use crate::progress::Progress;
use crate::terrain::Terrain;

/// Parameters of the flow reference.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FlowParams {
    /// Contributing area (km², > 0) from which a cell is a thalweg cell.
    pub min_area_km2: f64,
}

impl Default for FlowParams {
    fn default() -> Self {
        Self { min_area_km2: 1.0 }
    }
}

impl FlowParams {
    /// Checks the threshold is a positive area.
    pub fn validate(&self) -> Result<(), ValleyError> {
        if !(self.min_area_km2.is_finite() && self.min_area_km2 > 0.0) {
            return Err(ValleyError::InvalidParameter(format!(
                "flow accumulation threshold must be > 0 km², got {}",
                self.min_area_km2
            )));
        }
        Ok(())
    }
}

/// No receiver: an outlet or a no-fly cell.
pub const NO_RECEIVER: u32 = u32::MAX;

/// D8 neighbour offsets `(d_col, d_row)`: N, NE, E, SE, S, SW, W, NW.
const D8: [(isize, isize); 8] = crate::grid::COMPASS_8;

/// The next representable `f64` above `x` (finite `x`), without the newer std method.
#[inline]
fn next_up(x: f64) -> f64 {
    if x == 0.0 {
        f64::from_bits(1)
    } else if x > 0.0 {
        f64::from_bits(x.to_bits() + 1)
    } else {
        f64::from_bits(x.to_bits() - 1)
    }
}

/// Heap key of an open cell: its original `f32` elevation mapped to bits that sort as unsigned
/// integers in IEEE total order, above the cell index. Cells only enter the open heap with their
/// unmodified `f32` elevation, so one `u64` comparison gives the order (lowest elevation, then
/// lowest index) of a `(f64, u32)` pair compared with `total_cmp`, at integer speed.
#[inline]
fn open_key(z: f32, i: usize) -> Reverse<u64> {
    let b = z.to_bits();
    let ordered = if b & 0x8000_0000 != 0 {
        !b
    } else {
        b | 0x8000_0000
    };
    Reverse((u64::from(ordered) << 32) | i as u64)
}

/// Whether cell `(c, r)` is an outlet: on the border or next to a no-fly cell.
#[inline]
fn is_outlet(g: &[f32], w: usize, h: usize, c: usize, r: usize) -> bool {
    if c == 0 || r == 0 || c + 1 == w || r + 1 == h {
        return true;
    }
    D8.iter().any(|&(dc, dr)| {
        let i = (r as isize + dr) as usize * w + (c as isize + dc) as usize;
        g[i].is_nan()
    })
}

/// Priority-Flood+ε depression filling (see module docs). Returns the filled surface (`NaN`
/// on no-fly cells) and the outlet flags.
pub fn fill_depressions(
    elev: &Grid<f32>,
    progress: &mut dyn Progress,
) -> Result<(Vec<f64>, Vec<bool>), ValleyError> {
    let (w, h) = (elev.width(), elev.height());
    let g = elev.data();
    let n = w * h;
    let mut z: Vec<f64> = g.iter().map(|&v| f64::from(v)).collect();
    let mut closed = vec![false; n];
    let mut outlet = vec![false; n];
    let mut open = BinaryHeap::new();
    let mut pit: VecDeque<u32> = VecDeque::new();
    progress.start("filling depressions", n as u64);
    for r in 0..h {
        for c in 0..w {
            let i = r * w + c;
            if g[i].is_nan() {
                closed[i] = true;
            } else if is_outlet(g, w, h, c, r) {
                closed[i] = true;
                outlet[i] = true;
                open.push(open_key(g[i], i));
            }
        }
    }
    let offs = D8.map(|(dc, dr)| dr * w as isize + dc);
    let mut done = 0u64;
    loop {
        let i = if let Some(i) = pit.pop_front() {
            i as usize
        } else if let Some(Reverse(key)) = open.pop() {
            (key & 0xffff_ffff) as usize
        } else {
            break;
        };
        done += 1;
        if done % 65_536 == 0 {
            progress.advance(65_536);
            if progress.is_cancelled() {
                progress.finish();
                return Err(ValleyError::Cancelled);
            }
        }
        let (c, r) = (i % w, i / w);
        let zi = z[i];
        let lift = next_up(zi);
        let mut visit = |j: usize| {
            if closed[j] {
                return;
            }
            closed[j] = true;
            if z[j] <= lift {
                z[j] = lift;
                pit.push_back(j as u32);
            } else {
                open.push(open_key(g[j], j));
            }
        };
        if c == 0 || r == 0 || c + 1 == w || r + 1 == h {
            for &(dc, dr) in &D8 {
                let (nc, nr) = (c as isize + dc, r as isize + dr);
                if nc < 0 || nr < 0 || nc as usize >= w || nr as usize >= h {
                    continue;
                }
                visit(nr as usize * w + nc as usize);
            }
        } else {
            // Interior cell: all 8 neighbours are in the grid.
            for &off in &offs {
                visit((i as isize + off) as usize);
            }
        }
    }
    progress.finish();
    Ok((z, outlet))
}

/// D8 receivers on a filled surface (`NO_RECEIVER` for outlets and no-fly cells).
pub fn d8_receivers(
    filled: &[f64],
    outlet: &[bool],
    width: usize,
    progress: &mut dyn Progress,
) -> Result<Vec<u32>, ValleyError> {
    let w = width;
    let inv = [1.0, std::f64::consts::FRAC_1_SQRT_2];
    let mut rec = vec![NO_RECEIVER; filled.len()];
    par_rows(&mut rec, w, "flow directions", progress, |r, row| {
        for (c, o) in row.iter_mut().enumerate() {
            let i = r * w + c;
            let zi = filled[i];
            if outlet[i] || zi.is_nan() {
                continue;
            }
            let mut best = 0.0;
            for &(dc, dr) in &D8 {
                // Interior non-outlet cells have all 8 neighbours inside and valid.
                let j = (r as isize + dr) as usize * w + (c as isize + dc) as usize;
                let s = (zi - filled[j]) * inv[usize::from(dc != 0 && dr != 0)];
                if s > best {
                    best = s;
                    *o = j as u32;
                }
            }
        }
    })?;
    Ok(rec)
}

/// Contributing area of each cell (in units of one cell) by topological accumulation. Counts
/// of cells, exact in `u32` (a workspace has fewer than 2³² cells): 4 bytes per cell, and the
/// same values an `f64` sum of ones gives.
pub fn accumulate(receivers: &[u32], valid: impl Fn(usize) -> bool) -> Vec<u32> {
    let n = receivers.len();
    let mut donors = vec![0u8; n];
    for &r in receivers {
        if r != NO_RECEIVER {
            donors[r as usize] += 1;
        }
    }
    let mut acc: Vec<u32> = (0..n).map(|i| u32::from(valid(i))).collect();
    let mut stack: Vec<u32> = (0..n as u32).filter(|&i| donors[i as usize] == 0).collect();
    while let Some(i) = stack.pop() {
        let r = receivers[i as usize];
        if r == NO_RECEIVER {
            continue;
        }
        let r = r as usize;
        acc[r] += acc[i as usize];
        donors[r] -= 1;
        if donors[r] == 0 {
            stack.push(r as u32);
        }
    }
    acc
}

/// Contributing area (km²) of every cell: fill, D8, accumulation. `NaN` on no-fly cells.
pub fn flow_accumulation(
    terrain: &Terrain,
    progress: &mut dyn Progress,
) -> Result<Grid<f32>, ValleyError> {
    let (w, h) = (terrain.width(), terrain.height());
    let g = terrain.elevation().data();
    let (filled, outlet) = fill_depressions(terrain.elevation(), progress)?;
    let rec = d8_receivers(&filled, &outlet, w, progress)?;
    drop(filled);
    progress.start("flow accumulation", 0);
    let acc = accumulate(&rec, |i| !g[i].is_nan());
    progress.finish();
    let cell_km2 = terrain.cell_size() * terrain.cell_size() * 1e-6;
    let area = acc
        .iter()
        .zip(g)
        .map(|(&a, &z)| {
            if z.is_nan() {
                f32::NAN
            } else {
                (f64::from(a) * cell_km2) as f32
            }
        })
        .collect();
    Ok(Grid::from_vec(w, h, area).expect("size"))
}

/// Runs the flow reference: thalweg cells where the contributing area ≥ the threshold.
pub fn detect(
    terrain: &Terrain,
    params: &FlowParams,
    progress: &mut dyn Progress,
) -> Result<Detection, ValleyError> {
    params.validate()?;
    let area = flow_accumulation(terrain, progress)?;
    let thr = params.min_area_km2 as f32;
    let (w, h) = (terrain.width(), terrain.height());
    let g = terrain.elevation().data();
    let mut score = area.map(|&a| if a >= thr { a } else { 0.0 });
    // Cells inside a flat (all 8 neighbours at exactly the same elevation: sea, lakes, SRTM
    // water bodies) carry only the arbitrary ε-gradient flow lines: not thalwegs.
    score
        .data_mut()
        .par_chunks_mut(w)
        .enumerate()
        .for_each(|(r, row)| {
            if r == 0 || r + 1 >= h {
                return;
            }
            for (c, s) in row.iter_mut().enumerate().take(w - 1).skip(1) {
                if *s > 0.0 {
                    let z = g[r * w + c];
                    let flat = D8.iter().all(|&(dc, dr)| {
                        g[(r as isize + dr) as usize * w + (c as isize + dc) as usize] == z
                    });
                    if flat {
                        *s = 0.0;
                    }
                }
            }
        });
    let mask = score.map(|&s| s > 0.0);
    Ok(Detection { mask, score })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::NoProgress;

    /// The previous filling (a heap of `(f64, u32)` nodes compared with `total_cmp`), kept as
    /// an exact oracle for the packed-key heap.
    fn fill_reference(elev: &Grid<f32>) -> Vec<f64> {
        #[derive(PartialEq)]
        struct Node {
            z: f64,
            i: u32,
        }
        impl Eq for Node {}
        impl Ord for Node {
            fn cmp(&self, other: &Self) -> std::cmp::Ordering {
                other
                    .z
                    .total_cmp(&self.z)
                    .then_with(|| other.i.cmp(&self.i))
            }
        }
        impl PartialOrd for Node {
            fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
                Some(self.cmp(other))
            }
        }
        let (w, h) = (elev.width(), elev.height());
        let g = elev.data();
        let mut z: Vec<f64> = g.iter().map(|&v| f64::from(v)).collect();
        let mut closed = vec![false; w * h];
        let mut open = BinaryHeap::new();
        let mut pit: VecDeque<u32> = VecDeque::new();
        for r in 0..h {
            for c in 0..w {
                let i = r * w + c;
                if g[i].is_nan() {
                    closed[i] = true;
                } else if is_outlet(g, w, h, c, r) {
                    closed[i] = true;
                    open.push(Node {
                        z: z[i],
                        i: i as u32,
                    });
                }
            }
        }
        loop {
            let i = if let Some(i) = pit.pop_front() {
                i as usize
            } else if let Some(nd) = open.pop() {
                nd.i as usize
            } else {
                break;
            };
            let (c, r) = (i % w, i / w);
            let zi = z[i];
            for &(dc, dr) in &D8 {
                let (nc, nr) = (c as isize + dc, r as isize + dr);
                if nc < 0 || nr < 0 || nc as usize >= w || nr as usize >= h {
                    continue;
                }
                let j = nr as usize * w + nc as usize;
                if closed[j] {
                    continue;
                }
                closed[j] = true;
                let lift = next_up(zi);
                if z[j] <= lift {
                    z[j] = lift;
                    pit.push_back(j as u32);
                } else {
                    open.push(Node {
                        z: z[j],
                        i: j as u32,
                    });
                }
            }
        }
        z
    }

    fn same_bits(a: &[f64], b: &[f64]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
    }

    #[test]
    fn packed_heap_fills_exactly_like_the_node_heap() {
        let mut state = 99u64;
        let mut rnd = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as u32
        };
        // Rough terrain quantised to whole metres (many ties and flats), negative values, voids.
        let g = Grid::from_fn(61, 47, |c, r| {
            let v = rnd();
            if v % 37 == 0 {
                f32::NAN
            } else if (20..30).contains(&c) && (10..20).contains(&r) {
                -3.0
            } else {
                ((v % 13) as f32 - 4.0 + 0.3 * c as f32).round()
            }
        });
        let (z, _) = fill_depressions(&g, &mut NoProgress).unwrap();
        assert!(same_bits(&z, &fill_reference(&g)));
    }

    #[test]
    fn real_tile_fill_is_unchanged() {
        let path = crate::data_dir().join("S33W070.hgt");
        if !path.is_file() {
            eprintln!("skipping: {} not found", path.display());
            return;
        }
        let dem = crate::dem::open(&path).unwrap();
        let t = Terrain::from_dem(
            &dem,
            &crate::terrain::TerrainParams::default(),
            &mut NoProgress,
        )
        .unwrap();
        let (z, _) = fill_depressions(t.elevation(), &mut NoProgress).unwrap();
        assert!(same_bits(&z, &fill_reference(t.elevation())));
    }

    #[test]
    fn next_up_is_strictly_greater() {
        for x in [-3.5, -0.0, 0.0, 1e-300, 1.0, 6518.0] {
            assert!(next_up(x) > x, "{x}");
        }
    }

    #[test]
    fn fill_removes_pits_and_every_cell_drains() {
        // A bowl with a pit, sloping to the east edge.
        let mut g = Grid::from_fn(12, 9, |c, _| 100.0 - c as f32);
        *g.at_mut(5, 4) = 50.0;
        *g.at_mut(6, 4) = 10.0;
        let (z, outlet) = fill_depressions(&g, &mut NoProgress).unwrap();
        let rec = d8_receivers(&z, &outlet, 12, &mut NoProgress).unwrap();
        for i in 0..z.len() {
            if !outlet[i] {
                let r = rec[i];
                assert_ne!(r, NO_RECEIVER, "cell {i} has no receiver");
                assert!(z[r as usize] < z[i]);
            }
        }
        // The pit was raised to at least its spill height (the lowest rim cell, 93 m).
        assert!(z[4 * 12 + 6] >= 93.0);
        // Everything drains: total accumulation at outlets = all cells.
        let acc = accumulate(&rec, |_| true);
        let at_outlets: u32 = (0..z.len()).filter(|&i| outlet[i]).map(|i| acc[i]).sum();
        assert_eq!(at_outlets as usize, z.len());
    }

    #[test]
    fn voids_are_outlets_and_never_thalwegs() {
        let mut t = Terrain::from_fn(30, 30, 100.0, "v", |x, y| {
            0.2 * (x - 1550.0).abs() + 0.05 * y
        })
        .unwrap();
        for r in 10..14 {
            for c in 13..18 {
                *t.elevation_mut().at_mut(c, r) = f32::NAN;
            }
        }
        let d = detect(&t, &FlowParams { min_area_km2: 0.3 }, &mut NoProgress).unwrap();
        for r in 10..14 {
            for c in 13..18 {
                assert!(!*d.mask.at(c, r));
            }
        }
        assert!(d.count() > 0);
    }

    #[test]
    fn bad_threshold_is_an_error() {
        assert!(FlowParams { min_area_km2: 0.0 }.validate().is_err());
        assert!(
            FlowParams {
                min_area_km2: f64::NAN
            }
            .validate()
            .is_err()
        );
    }
}
