//! The valley-detection entry point: [`detect`] runs one detector, or combines several, and
//! returns a [`ValleyMap`].
//!
//! Methods ([`Method`]): the paper's curvature criterion (Eq. 5–6, [`super::curvature`]), its
//! lateral-obstruction test (Eq. 7–9, [`super::obstruction`]), the hydrological thalweg
//! reference ([`super::flow`]), or a combination of the three ([`Combine`]): each detector
//! *supports* a cell when it has a valley cell within `combine_tolerance_cells` (Chebyshev
//! distance, so that 1-cell lines offset by one cell still agree) and carries its weight
//! ([`ValleyParams::combine_weights`], curvature, obstruction, flow; a detector of weight 0 is
//! not run); a cell is a combined valley cell when at least one weighted detector found it and
//! the supporting weight is enough (all weights for [`Combine::Intersection`], any for
//! [`Combine::Union`], at least `k` for [`Combine::Vote`]). The combined score is the
//! supporting weight. Default: weights 1, 1, 2 and a vote of 2, i.e. a flow thalweg, or a cell
//! both paper detectors support (chosen by measured agreement, docs/VALLEYS.md and
//! docs/DECISIONS.md).
//!
//! Degenerate terrain (all flat, all no-fly) gives an empty map and a note through
//! [`Progress::note`], never an error or a panic; parameters out of range give
//! [`ValleyError::InvalidParameter`].

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::ValleyMap;
use super::curvature::{self, CurvatureParams};
use super::flow::{self, FlowParams};
use super::obstruction::{self, ObstructionParams};
use crate::grid::Grid;
use crate::progress::Progress;
use crate::terrain::Terrain;

/// Errors from valley detection.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValleyError {
    /// A parameter is out of range; the message names it and the allowed range.
    #[error("invalid valley parameter: {0}")]
    InvalidParameter(String),
    /// The work was cancelled through [`Progress::is_cancelled`].
    #[error("valley detection was cancelled")]
    Cancelled,
}

/// Which detector to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Principal-curvature valley lines (paper Eq. 5–6, after Page et al.); the paper's
    /// detector ([`PAPER_METHOD`]) and the default: a local detector, so `plan` can build a
    /// corridor (docs/DECISIONS.md, "Default valley detector").
    #[default]
    Curvature,
    /// Lateral obstruction on both sides over a set of headings (paper Eq. 7–9).
    Obstruction,
    /// Hydrological thalwegs: Priority-Flood, D8, flow accumulation above a threshold.
    Flow,
    /// The three detectors combined by [`ValleyParams::combine`] and
    /// [`ValleyParams::combine_weights`]: the best agreement with independent references on
    /// the real tiles (docs/VALLEYS.md), but global (it includes `Flow`): `--valleys combined`.
    Combined,
}

impl Method {
    /// The lower-case name used on the command line and in reports.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Curvature => "curvature",
            Method::Obstruction => "obstruction",
            Method::Flow => "flow",
            Method::Combined => "combined",
        }
    }
}

/// The paper's detector (Eq. 5–6): what the paper objective uses unless a detector is named,
/// so that paper-reproduction runs do not follow a change of the default.
pub const PAPER_METHOD: Method = Method::Curvature;

/// How [`Method::Combined`] merges the detectors (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Combine {
    /// Any detector.
    Union,
    /// All three detectors must support the cell.
    Intersection,
    /// The supporting detectors' weights must add up to at least this (1 to the sum of the
    /// weights; with unit weights, the number of detectors).
    Vote(u8),
}

impl Default for Combine {
    fn default() -> Self {
        Combine::Vote(2)
    }
}

/// Parameters of [`detect`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct ValleyParams {
    /// The detector.
    pub method: Method,
    /// Curvature detector parameters.
    pub curvature: CurvatureParams,
    /// Obstruction detector parameters.
    pub obstruction: ObstructionParams,
    /// Flow reference parameters.
    pub flow: FlowParams,
    /// How [`Method::Combined`] merges the detectors.
    pub combine: Combine,
    /// Support distance for combining, in cells (Chebyshev); default 1.
    pub combine_tolerance_cells: Option<usize>,
    /// Weights of curvature, obstruction and flow in [`Method::Combined`] (0–3 each, not all
    /// 0); `None` = [`DEFAULT_COMBINE_WEIGHTS`].
    pub combine_weights: Option<[u8; 3]>,
}

/// Default weights of curvature, obstruction and flow in [`Method::Combined`].
pub const DEFAULT_COMBINE_WEIGHTS: [u8; 3] = [1, 1, 2];

impl ValleyParams {
    /// The combine weights (curvature, obstruction, flow) in effect.
    pub fn weights(&self) -> [u8; 3] {
        self.combine_weights.unwrap_or(DEFAULT_COMBINE_WEIGHTS)
    }

    /// Checks the parameters the chosen method uses.
    pub fn validate(&self) -> Result<(), ValleyError> {
        let w = self.weights();
        let uses =
            |m: Method, i: usize| self.method == m || (self.method == Method::Combined && w[i] > 0);
        if uses(Method::Curvature, 0) {
            self.curvature.validate()?;
        }
        if uses(Method::Obstruction, 1) {
            self.obstruction.validate()?;
        }
        if uses(Method::Flow, 2) {
            self.flow.validate()?;
        }
        if self.method == Method::Combined {
            let weights = self.weights();
            if weights.iter().any(|&x| x > 3) || weights.iter().all(|&x| x == 0) {
                return Err(ValleyError::InvalidParameter(format!(
                    "combine weights must be 0-3 each and not all 0, got {weights:?}"
                )));
            }
            let total: u8 = weights.iter().sum();
            if let Combine::Vote(k) = self.combine {
                if !(1..=total).contains(&k) {
                    return Err(ValleyError::InvalidParameter(format!(
                        "combine vote must be between 1 and the sum of the weights ({total}), \
                         got {k}"
                    )));
                }
            }
            if self.combine_tolerance_cells.is_some_and(|t| t > 16) {
                return Err(ValleyError::InvalidParameter(
                    "combine tolerance must be at most 16 cells".into(),
                ));
            }
        }
        Ok(())
    }
}

/// A detector's output: a valley mask and a score raster (0 where not a valley).
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Valley cells.
    pub mask: Grid<bool>,
    /// Detector strength (units depend on the detector; 0 off the valleys).
    pub score: Grid<f32>,
}

impl Detection {
    /// An empty detection of the terrain's size.
    pub fn empty(width: usize, height: usize) -> Self {
        Self {
            mask: Grid::new(width, height, false),
            score: Grid::new(width, height, 0.0),
        }
    }

    /// Number of valley cells.
    pub fn count(&self) -> usize {
        self.mask.data().iter().filter(|&&m| m).count()
    }
}

/// Detects valleys on `terrain` with `params` and builds the [`ValleyMap`] (valley points,
/// exact distance raster, kd-tree). No-fly cells are never valley cells.
pub fn detect(
    terrain: &Terrain,
    params: &ValleyParams,
    progress: &mut dyn Progress,
) -> Result<ValleyMap, ValleyError> {
    let det = detect_mask(terrain, params, progress)?;
    if det.count() == 0 {
        progress.note(&format!(
            "{} detector found no valley points on {}",
            params.method.name(),
            terrain.name
        ));
    }
    progress.start("valley map", 0);
    let map = ValleyMap::from_mask(terrain, det.mask, det.score, params.method.name());
    progress.finish();
    Ok(map)
}

/// Runs the detector(s) and returns the raw mask and score (no [`ValleyMap`]).
pub fn detect_mask(
    terrain: &Terrain,
    params: &ValleyParams,
    progress: &mut dyn Progress,
) -> Result<Detection, ValleyError> {
    params.validate()?;
    let (w, h) = (terrain.width(), terrain.height());
    if let Some(reason) = degenerate(terrain) {
        progress.note(&format!("{}: {reason}; no valleys", terrain.name));
        return Ok(Detection::empty(w, h));
    }
    match params.method {
        Method::Curvature => curvature::detect(terrain, &params.curvature, progress),
        Method::Obstruction => obstruction::detect(terrain, &params.obstruction, progress),
        Method::Flow => flow::detect(terrain, &params.flow, progress),
        Method::Combined => {
            let weights = params.weights();
            let mut parts = Vec::new();
            let mut used = Vec::new();
            for (i, &wt) in weights.iter().enumerate() {
                if wt == 0 {
                    continue;
                }
                parts.push(match i {
                    0 => curvature::detect(terrain, &params.curvature, progress)?,
                    1 => {
                        // Probes beyond the map are skipped anyway: on a map smaller than the
                        // radius, combining probes to the larger map side instead of failing.
                        let (wm, hm) = terrain.extent();
                        let o = ObstructionParams {
                            radius_m: params.obstruction.radius_m.min(wm.max(hm)),
                            ..params.obstruction
                        };
                        obstruction::detect(terrain, &o, progress)?
                    }
                    _ => flow::detect(terrain, &params.flow, progress)?,
                });
                used.push(u32::from(wt));
            }
            let need = match params.combine {
                Combine::Union => 1,
                Combine::Intersection => used.iter().sum(),
                Combine::Vote(k) => u32::from(k),
            };
            Ok(combine_weighted(
                &parts,
                &used,
                need,
                params.combine_tolerance_cells.unwrap_or(1),
            ))
        }
    }
}

/// Why the terrain cannot hold valleys (all no-fly, or flat to 1 mm), if so.
fn degenerate(terrain: &Terrain) -> Option<&'static str> {
    let (lo, hi) = terrain.elevation_range();
    if !(lo.is_finite() && hi.is_finite()) {
        Some("every cell is no-fly (nodata)")
    } else if hi - lo < 1e-3 {
        Some("the terrain is flat")
    } else {
        None
    }
}

/// Combines detections: a cell is kept when some detector found it and at least `need`
/// detectors have a valley cell within `tol` cells (Chebyshev). Score = supporting detectors.
pub fn combine(parts: &[Detection], need: usize, tol: usize) -> Detection {
    let ones = vec![1; parts.len()];
    combine_weighted(parts, &ones, u32::try_from(need).unwrap_or(u32::MAX), tol)
}

/// Weighted [`combine`]: a cell is kept when some detector of weight > 0 found it and the weights of the
/// detectors with a valley cell within `tol` cells (Chebyshev) add up to at least `need`.
/// Score = the supporting weight. `weights` has one entry per part.
pub fn combine_weighted(parts: &[Detection], weights: &[u32], need: u32, tol: usize) -> Detection {
    assert_eq!(parts.len(), weights.len(), "one weight per detection");
    let Some(first) = parts.first() else {
        return Detection::empty(0, 0);
    };
    let (w, h) = (first.mask.width(), first.mask.height());
    let dilated: Vec<Grid<bool>> = parts.iter().map(|p| dilate(&p.mask, tol)).collect();
    let mut mask = vec![false; w * h];
    let mut score = vec![0.0f32; w * h];
    mask.par_iter_mut()
        .zip(score.par_iter_mut())
        .enumerate()
        .for_each(|(i, (m, s))| {
            if !parts
                .iter()
                .zip(weights)
                .any(|(p, &wt)| wt > 0 && p.mask.data()[i])
            {
                return;
            }
            let votes: u32 = dilated
                .iter()
                .zip(weights)
                .filter(|(d, _)| d.data()[i])
                .map(|(_, &wt)| wt)
                .sum();
            if votes >= need {
                *m = true;
                *s = votes as f32;
            }
        });
    Detection {
        mask: Grid::from_vec(w, h, mask).expect("size"),
        score: Grid::from_vec(w, h, score).expect("size"),
    }
}

/// Chebyshev dilation of a mask by `r` cells (separable max filter).
pub(crate) fn dilate(mask: &Grid<bool>, r: usize) -> Grid<bool> {
    if r == 0 {
        return mask.clone();
    }
    let (w, h) = (mask.width(), mask.height());
    let src = mask.data();
    let mut horiz = vec![false; w * h];
    horiz.par_chunks_mut(w).enumerate().for_each(|(row, out)| {
        let line = &src[row * w..(row + 1) * w];
        for (c, o) in out.iter_mut().enumerate() {
            let a = c.saturating_sub(r);
            let b = (c + r).min(w - 1);
            *o = line[a..=b].iter().any(|&v| v);
        }
    });
    let mut out = vec![false; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(row, o)| {
        let a = row.saturating_sub(r);
        let b = (row + r).min(h - 1);
        for (c, v) in o.iter_mut().enumerate() {
            *v = (a..=b).any(|rr| horiz[rr * w + c]);
        }
    });
    Grid::from_vec(w, h, out).expect("size")
}

/// Rows per progress step of the row-parallel kernels.
const BLOCK_ROWS: usize = 64;

/// Fills `out` (row-major, `width` per row) with `f(row, row_slice)` in parallel, a block of
/// rows at a time, reporting progress in rows and honouring cancellation between blocks.
/// Deterministic: each row is written by exactly one call.
pub(crate) fn par_rows<T: Send>(
    out: &mut [T],
    width: usize,
    phase: &str,
    progress: &mut dyn Progress,
    f: impl Fn(usize, &mut [T]) + Sync,
) -> Result<(), ValleyError> {
    let height = out.len() / width.max(1);
    progress.start(phase, height as u64);
    for (b, block) in out.chunks_mut(BLOCK_ROWS * width).enumerate() {
        if progress.is_cancelled() {
            progress.finish();
            return Err(ValleyError::Cancelled);
        }
        let rows = block.len() / width;
        block
            .par_chunks_mut(width)
            .enumerate()
            .for_each(|(k, row)| f(b * BLOCK_ROWS + k, row));
        progress.advance(rows as u64);
    }
    progress.finish();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::NoteCollector;

    #[test]
    fn dilate_is_chebyshev() {
        let mut m = Grid::new(7, 6, false);
        *m.at_mut(3, 2) = true;
        let d = dilate(&m, 1);
        for r in 0..6usize {
            for c in 0..7usize {
                let expect = c.abs_diff(3) <= 1 && r.abs_diff(2) <= 1;
                assert_eq!(*d.at(c, r), expect, "({c},{r})");
            }
        }
    }

    #[test]
    fn combine_rules() {
        let mk = |cells: &[(usize, usize)]| {
            let mut d = Detection::empty(10, 10);
            for &(c, r) in cells {
                *d.mask.at_mut(c, r) = true;
            }
            d
        };
        let parts = [mk(&[(2, 2), (7, 7)]), mk(&[(3, 2)]), mk(&[(2, 3), (0, 9)])];
        let union = combine(&parts, 1, 1);
        assert_eq!(union.count(), 5);
        let all = combine(&parts, 3, 1);
        assert!(*all.mask.at(2, 2) && *all.mask.at(3, 2) && *all.mask.at(2, 3));
        assert!(!*all.mask.at(7, 7) && !*all.mask.at(0, 9));
        assert_eq!(*all.score.at(2, 2), 3.0);
        let strict = combine(&parts, 2, 0);
        assert_eq!(strict.count(), 0);
    }

    #[test]
    fn weighted_combine_rules() {
        let mk = |cells: &[(usize, usize)]| {
            let mut d = Detection::empty(10, 10);
            for &(c, r) in cells {
                *d.mask.at_mut(c, r) = true;
            }
            d
        };
        // Curvature and obstruction agree at (2, 2); flow alone at (7, 7); curvature alone
        // at (0, 9).
        let parts = [mk(&[(2, 2), (0, 9)]), mk(&[(2, 3)]), mk(&[(7, 7)])];
        let d = combine_weighted(&parts, &[1, 1, 2], 2, 1);
        assert!(*d.mask.at(2, 2) && *d.mask.at(2, 3) && *d.mask.at(7, 7));
        assert!(!*d.mask.at(0, 9));
        assert_eq!((*d.score.at(2, 2), *d.score.at(7, 7)), (2.0, 2.0));
        // Flow confirmed by a paper detector only.
        let d = combine_weighted(&parts, &[1, 1, 2], 3, 1);
        assert_eq!(d.count(), 0);
        // Unit weights are the plain vote.
        assert_eq!(
            combine_weighted(&parts, &[1, 1, 1], 2, 1),
            combine(&parts, 2, 1)
        );
    }

    #[test]
    fn bad_combine_weights_are_errors() {
        for (weights, vote) in [([0, 0, 0], 1), ([1, 4, 1], 1), ([1, 1, 2], 5)] {
            let params = ValleyParams {
                method: Method::Combined,
                combine: Combine::Vote(vote),
                combine_weights: Some(weights),
                ..ValleyParams::default()
            };
            let e = params.validate().unwrap_err();
            assert!(e.to_string().contains("combine"), "{e}");
        }
        // A weight-0 detector's parameters are not checked (it is not run).
        let params = ValleyParams {
            method: Method::Combined,
            combine_weights: Some([1, 0, 2]),
            obstruction: ObstructionParams {
                radius_m: -1.0,
                ..ObstructionParams::default()
            },
            ..ValleyParams::default()
        };
        assert!(params.validate().is_ok());
    }

    #[test]
    fn flat_map_is_empty_with_a_note() {
        let t = Terrain::from_fn(30, 30, 10.0, "flat", |_, _| 100.0).unwrap();
        for method in [
            Method::Curvature,
            Method::Obstruction,
            Method::Flow,
            Method::Combined,
        ] {
            let mut notes = NoteCollector::default();
            let params = ValleyParams {
                method,
                obstruction: ObstructionParams {
                    radius_m: 100.0,
                    ..ObstructionParams::default()
                },
                ..ValleyParams::default()
            };
            let vm = detect(&t, &params, &mut notes).unwrap();
            assert!(vm.is_empty());
            assert!(notes.notes.iter().any(|n| n.contains("flat")), "{notes:?}");
        }
    }

    #[test]
    fn bad_combine_vote_is_an_error() {
        let t = Terrain::from_fn(10, 10, 10.0, "p", |x, _| x).unwrap();
        let params = ValleyParams {
            method: Method::Combined,
            combine: Combine::Vote(0),
            obstruction: ObstructionParams {
                radius_m: 50.0,
                ..ObstructionParams::default()
            },
            ..ValleyParams::default()
        };
        let e = detect(&t, &params, &mut crate::progress::NoProgress).unwrap_err();
        assert!(e.to_string().contains("vote"), "{e}");
    }
}
