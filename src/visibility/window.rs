//! Masking fields for a corridor workspace: the threats' fields over the corridor's cells,
//! equal to the fields a whole-area workspace would hold there, without building the whole
//! area.
//!
//! A line of sight from a threat to a corridor cell crosses only the terrain in the bounding
//! box of the threat's cell and the corridor, and nothing beyond the threat's range is seen.
//! [`corridor_masking`] therefore builds the window of the source's workspace frame that
//! covers, for every threat, that box clipped to its range square (grown by three cells for
//! the sweep's interpolation and the half-cell beside which its rays set cells; the corridor's
//! own terrain when it already covers them), places the threats in frame coordinates, and
//! sweeps each field over the corridor's cells only ([`MaskingField::compute_on`]: the rays of
//! the whole frame's field that pass over the corridor, each until it leaves it).
//!
//! # Equality with a whole-area field
//! Every lookup is made in frame coordinates with the whole frame's arithmetic
//! ([`FrameView`]), so where the window's cells are the whole workspace's cells — a DEM whose
//! grid is kept (projected, north-up), or any window whose NW corner lies on the resampling
//! lattice ([`Terrain::from_dem_window`]) and whose values the conservative envelope did not
//! raise differently — the field over the corridor is the whole-area field bit for bit
//! (`tests/it/masking.rs`). A resampled DEM's envelope is computed from the source samples a
//! window holds, so there the window's cells agree with the whole area's within the largest
//! raise (docs/REGIONS.md), and so does the field's terrain.
//!
//! [`MaskingField::compute_on`]: super::MaskingField::compute_on

use super::cache::FieldCache;
use super::field::{FrameView, site_box};
use super::{Masking, MaskingField, SweepParams, Threat, VisibilityError};
use crate::progress::Progress;
use crate::terrain::build::LATTICE_STEP;
use crate::terrain::corridor::{CorridorError, WindowSource};
use crate::terrain::utm::Utm;
use crate::terrain::{CellWindow, Frame, Terrain, TerrainParams};

/// Cells added around every line-of-sight box (see the module docs).
pub const PAD_CELLS: usize = 3;

/// Why a corridor's masking could not be computed.
#[derive(Debug, thiserror::Error)]
pub enum WindowMaskingError {
    /// A threat or a field failed (off the map, over nodata, too many cells, cancelled).
    #[error(transparent)]
    Visibility(#[from] VisibilityError),
    /// Building the window of terrain failed.
    #[error(transparent)]
    Corridor(#[from] CorridorError),
}

/// The position of `terrain`, a window of `frame`'s grid, in frame cells; an error when it is
/// not one (another cell size, or not on whole cells).
pub fn window_in_frame(terrain: &Terrain, frame: &Frame) -> Result<CellWindow, VisibilityError> {
    let cell = frame.cell_size;
    let bad = || {
        VisibilityError::InvalidParameter(format!(
            "the {}x{}-cell workspace is not a window of the source's {}x{}-cell grid",
            terrain.width(),
            terrain.height(),
            frame.width,
            frame.height
        ))
    };
    if (terrain.cell_size() - cell).abs() > 1e-9 * cell {
        return Err(bad());
    }
    let (oe, on) = terrain.origin();
    let c = (oe - frame.origin_e) / cell;
    let top = frame.origin_n + frame.height as f64 * cell;
    let r = (top - (on + terrain.height() as f64 * cell)) / cell;
    if !(c.is_finite() && r.is_finite())
        || (c - c.round()).abs() > 1e-6
        || (r - r.round()).abs() > 1e-6
        || c.round() < 0.0
        || r.round() < 0.0
    {
        return Err(bad());
    }
    let (c0, r0) = (c.round() as usize, r.round() as usize);
    let w = CellWindow {
        c0,
        r0,
        c1: c0 + terrain.width(),
        r1: r0 + terrain.height(),
    };
    if w.c1 > frame.width || w.r1 > frame.height {
        return Err(bad());
    }
    Ok(w)
}

/// Frame workspace coordinates `(x, y)` of `threat`, as [`Terrain::from_latlon`] computes
/// them on the whole frame's workspace; a placement error when it lies outside the frame.
pub fn frame_position(frame: &Frame, threat: &Threat) -> Result<(f64, f64), VisibilityError> {
    threat.validate()?;
    let place = |reason: String| VisibilityError::Placement {
        name: threat.name.clone(),
        reason: format!("at {:.5}, {:.5} {reason}", threat.lat, threat.lon),
    };
    let (e, n) = match Utm::from_crs(&frame.crs) {
        Some(u) if threat.lon.is_finite() => u.forward(threat.lon, threat.lat),
        _ => frame
            .crs
            .from_lonlat(threat.lon, threat.lat)
            .map_err(|e| place(format!("cannot be projected: {e}")))?,
    };
    let (x, y) = (e - frame.origin_e, n - frame.origin_n);
    let (w, h) = (
        frame.width as f64 * frame.cell_size,
        frame.height as f64 * frame.cell_size,
    );
    if !(x.is_finite() && y.is_finite() && x >= 0.0 && y >= 0.0 && x <= w && y <= h) {
        return Err(place(format!(
            "is off the map ({x:.0} m, {y:.0} m; the DEM's area is {w:.0} m x {h:.0} m)"
        )));
    }
    Ok((x, y))
}

/// The frame cells whose terrain the fields of threats at `positions` (frame coordinates,
/// with their ranges in m) over `target` need: `target` and, per threat whose range square
/// meets it, the bounding box of its cell and the part of `target` within its range square,
/// grown by [`PAD_CELLS`]; the NW corner snapped down to the resampling lattice
/// ([`LATTICE_STEP`]), clipped to the frame. (A threat out of range of the whole target has an
/// empty field; only its ground is read, see [`corridor_masking`].)
pub fn obstacle_window(
    frame: &Frame,
    target: CellWindow,
    positions: &[(f64, f64, f64)],
) -> CellWindow {
    let cell = frame.cell_size;
    let (fw, fh) = (frame.width, frame.height);
    let (mut c0, mut r0, mut c1, mut r1) = (target.c0, target.r0, target.c1, target.r1);
    for &(x, y, range_m) in positions {
        let site = super::Site {
            name: String::new(),
            x,
            y,
            ground_m: 0.0,
            eye_m: 0.0,
            range_m,
            weight: 0.0,
        };
        let b = site_box(&site, cell, fh, fw);
        let (oc, or) = (x / cell - 0.5, fh as f64 - 0.5 - y / cell);
        let (ec0, er0) = (oc.floor().max(0.0) as usize, or.floor().max(0.0) as usize);
        let (ec1, er1) = (
            (oc.ceil().max(0.0) as usize).min(fw - 1),
            (or.ceil().max(0.0) as usize).min(fh - 1),
        );
        // The target's part within range (inclusive), then the box with the eye's cell; a
        // threat out of range of the whole target needs nothing (its field is empty).
        let (tc0, tr0) = (target.c0.max(b[0]), target.r0.max(b[1]));
        let (tc1, tr1) = (
            (target.c1.saturating_sub(1)).min(b[2]),
            (target.r1.saturating_sub(1)).min(b[3]),
        );
        if tc0 > tc1 || tr0 > tr1 {
            continue;
        }
        let (bc0, br0, bc1, br1) = (ec0.min(tc0), er0.min(tr0), ec1.max(tc1), er1.max(tr1));
        c0 = c0.min(bc0.saturating_sub(PAD_CELLS));
        r0 = r0.min(br0.saturating_sub(PAD_CELLS));
        c1 = c1.max((bc1 + PAD_CELLS + 1).min(fw));
        r1 = r1.max((br1 + PAD_CELLS + 1).min(fh));
    }
    CellWindow {
        c0: c0 / LATTICE_STEP * LATTICE_STEP,
        r0: r0 / LATTICE_STEP * LATTICE_STEP,
        c1,
        r1,
    }
}

/// True when `inner` lies inside `outer`.
fn inside(inner: CellWindow, outer: CellWindow) -> bool {
    inner.c0 >= outer.c0 && inner.r0 >= outer.r0 && inner.c1 <= outer.c1 && inner.r1 <= outer.r1
}

/// The masking fields of `threats` over `corridor`, a window of `source`'s workspace frame
/// (built with `params`), on `corridor`'s grid: see the module docs. Threats may lie anywhere
/// on the source's area (outside the corridor too); one outside it is a placement error. The
/// window of terrain between the threats and the corridor is built from `source` unless the
/// corridor already covers it. When the source has a cache folder
/// ([`WindowSource::derived_cache`]), the fields are read from and stored in its
/// [`super::cache`].
pub fn corridor_masking(
    source: &dyn WindowSource,
    params: &TerrainParams,
    corridor: &Terrain,
    threats: &[Threat],
    sweep: &SweepParams,
    progress: &mut dyn Progress,
) -> Result<Masking, WindowMaskingError> {
    let frame = source.frame(params).map_err(CorridorError::from)?;
    let target = window_in_frame(corridor, &frame)?;
    let mut positions = Vec::with_capacity(threats.len());
    for t in threats {
        let (x, y) = frame_position(&frame, t)?;
        positions.push((x, y, t.range_m));
    }
    let need = obstacle_window(&frame, target, &positions);
    // The field cache (when the source has one): one entry per threat, keyed by everything
    // its values depend on (see [`super::cache`]).
    let cache = source
        .derived_cache()
        .map(|(dir, id)| (FieldCache::new(&dir), id));
    let keys: Vec<Option<String>> = threats
        .iter()
        .map(|t| {
            let (_, id) = cache.as_ref()?;
            Some(format!(
                "thalweg {} masking field v1\n{id}{}\n{target:?}\n{need:?}\n{} {} {} {}\n{}",
                env!("CARGO_PKG_VERSION"),
                serde_json::to_string(params).ok()?,
                t.lat.to_bits(),
                t.lon.to_bits(),
                t.height_agl_m.to_bits(),
                t.range_m.to_bits(),
                serde_json::to_string(sweep).ok()?
            ))
        })
        .collect();
    let mut fields: Vec<Option<MaskingField>> = threats
        .iter()
        .zip(&keys)
        .map(|(t, k)| {
            let (c, _) = cache.as_ref()?;
            c.load(k.as_ref()?).map(|f| f.relabelled(&t.name, t.weight))
        })
        .collect();
    let hits = fields.iter().filter(|f| f.is_some()).count();
    if let Some((c, _)) = &cache
        && hits > 0
    {
        progress.note(&format!(
            "masking fields of {hits} of {} threats from the cache ({})",
            threats.len(),
            c.dir().display()
        ));
    }
    let missing: Vec<usize> = (0..threats.len())
        .filter(|&i| fields[i].is_none())
        .collect();
    if !missing.is_empty() {
        let built;
        let view = if inside(need, target) {
            FrameView::new(
                corridor,
                (target.c0, target.r0),
                (frame.width, frame.height),
            )?
        } else {
            if progress.is_cancelled() {
                return Err(VisibilityError::Cancelled.into());
            }
            progress.start("terrain between the threats and the corridor", 0);
            let t = source.window(params, need, progress)?;
            progress.finish();
            if (t.width(), t.height()) != (need.width(), need.height()) {
                return Err(VisibilityError::InvalidParameter(format!(
                    "the terrain window {need:?} was built with {}x{} cells",
                    t.width(),
                    t.height()
                ))
                .into());
            }
            built = t;
            FrameView::new(&built, (need.c0, need.r0), (frame.width, frame.height))?
        };
        // Threats out of range of the whole corridor: only their ground is read (a few cells
        // around them), for the same placement checks as on the whole area; empty fields.
        let in_range = |i: usize| {
            let (x, y, range_m) = positions[i];
            let b = site_box(
                &super::Site {
                    name: String::new(),
                    x,
                    y,
                    ground_m: 0.0,
                    eye_m: 0.0,
                    range_m,
                    weight: 0.0,
                },
                frame.cell_size,
                frame.height,
                frame.width,
            );
            b[0] < target.c1 && b[2] >= target.c0 && b[1] < target.r1 && b[3] >= target.r0
        };
        let mut sites = Vec::with_capacity(missing.len());
        let mut far = Vec::new();
        for &i in &missing {
            let (t, (x, y, _)) = (&threats[i], positions[i]);
            if in_range(i) {
                sites.push(view.site(&t.name, (x, y), t.height_agl_m, t.range_m, t.weight)?);
                continue;
            }
            let cell = frame.cell_size;
            let (oc, or) = (x / cell - 0.5, frame.height as f64 - 0.5 - y / cell);
            let c0 = (oc.floor().max(0.0) as usize).saturating_sub(2) / LATTICE_STEP * LATTICE_STEP;
            let r0 = (or.floor().max(0.0) as usize).saturating_sub(2) / LATTICE_STEP * LATTICE_STEP;
            let small = CellWindow {
                c0,
                r0,
                c1: (oc.ceil().max(0.0) as usize + 3).min(frame.width),
                r1: (or.ceil().max(0.0) as usize + 3).min(frame.height),
            };
            let ground = source.window(params, small, progress)?;
            let v = FrameView::new(&ground, (small.c0, small.r0), (frame.width, frame.height))?;
            let site = v.site(&t.name, (x, y), t.height_agl_m, t.range_m, t.weight)?;
            far.push((i, MaskingField::compute_on(&v, &site, sweep, target)?));
        }
        let near: Vec<usize> = missing
            .iter()
            .copied()
            .filter(|&i| !far.iter().any(|(j, _)| *j == i))
            .collect();
        let computed = Masking::compute_on(&view, &sites, sweep, target, progress)?;
        let all = near
            .iter()
            .copied()
            .zip(computed.fields().iter().cloned())
            .chain(far);
        for (i, f) in all {
            if let (Some((c, _)), Some(k)) = (&cache, &keys[i]) {
                // A failed store only costs a later recomputation.
                let _ = c.store(k, &f);
            }
            fields[i] = Some(f.clone());
        }
    }
    let fields = fields
        .into_iter()
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| VisibilityError::InvalidParameter("a masking field is missing".into()))?;
    Ok(Masking::from_fields(fields)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Crs, Grid};
    use crate::visibility::Site;

    fn hills() -> Terrain {
        Terrain::from_fn(96, 72, 50.0, "hills", |x, y| {
            300.0
                + 140.0 * (x / 310.0).sin() * (y / 270.0).cos()
                + 60.0 * (x / 130.0 + y / 170.0).sin()
                + 0.04 * x
        })
        .unwrap()
    }

    fn frame_of(t: &Terrain) -> Frame {
        Frame {
            width: t.width(),
            height: t.height(),
            cell_size: t.cell_size(),
            origin_e: t.origin().0,
            origin_n: t.origin().1,
            crs: t.crs().clone(),
        }
    }

    /// The window `w` of `t` as a terrain of its own (the same cell values).
    fn crop(t: &Terrain, w: CellWindow) -> Terrain {
        let g = Grid::from_fn(w.width(), w.height(), |c, r| {
            *t.elevation().at(w.c0 + c, w.r0 + r)
        });
        let cell = t.cell_size();
        Terrain::from_grid(
            g,
            cell,
            t.origin().0 + w.c0 as f64 * cell,
            t.origin().1 + (t.height() - w.r1) as f64 * cell,
            t.crs().clone(),
            "crop",
        )
        .unwrap()
    }

    #[test]
    fn fields_on_a_window_equal_the_whole_field_over_the_target_bit_for_bit() {
        let t = hills();
        let frame = frame_of(&t);
        let target = CellWindow {
            c0: 48,
            r0: 16,
            c1: 84,
            r1: 52,
        };
        let p = SweepParams::default();
        let cell = t.cell_size();
        // Inside the target; west of it (outside); north-west with a range that reaches only
        // part of it; out of range of it entirely.
        let cases = [
            (3010.0, 2010.0, 12.0, 8000.0),
            (610.0, 1490.0, 10.0, 30_000.0),
            (400.0, 3300.0, 25.0, 2600.0),
            (300.0, 300.0, 10.0, 900.0),
        ];
        for (i, &(x, y, h, range)) in cases.iter().enumerate() {
            let whole_site = Site::new(&t, "s", x, y, h, range, 2.0).unwrap();
            let whole = MaskingField::compute(&t, &whole_site, &p).unwrap();
            let need = obstacle_window(&frame, target, &[(x, y, range)]);
            assert!(need.cells() < t.width() * t.height(), "case {i}: {need:?}");
            let part = crop(&t, need);
            let view = FrameView::new(&part, (need.c0, need.r0), (t.width(), t.height())).unwrap();
            // (A site out of range of the target lies outside the window: placed on the
            // whole frame, as `corridor_masking` places it on a window of its own.)
            let site = match view.site("s", (x, y), h, range, 2.0) {
                Ok(s) => s,
                Err(_) if i == 3 => FrameView::whole(&t)
                    .site("s", (x, y), h, range, 2.0)
                    .unwrap(),
                Err(e) => panic!("case {i}: {e}"),
            };
            assert_eq!(site.eye_m.to_bits(), whole_site.eye_m.to_bits());
            let f = MaskingField::compute_on(&view, &site, &p, target).unwrap();
            assert_eq!(f.grid_size(), (target.width(), target.height()));
            let mut finite = 0;
            for r in target.r0..target.r1 {
                for c in target.c0..target.c1 {
                    let (a, b) = (f.at_cell(c - target.c0, r - target.r0), whole.at_cell(c, r));
                    assert_eq!(
                        a.to_bits(),
                        b.to_bits(),
                        "case {i}: cell {c},{r}: {a} vs {b}"
                    );
                    finite += usize::from(a.is_finite());
                }
            }
            // The cases reach all, part, part and none of the target.
            let all = target.cells();
            match i {
                0 | 1 => assert_eq!(finite, all, "case {i}"),
                2 => assert!(finite > 0 && finite < all, "case {i}: {finite}"),
                _ => assert_eq!(finite, 0, "case {i}"),
            }
            // Lookups and range tests at the same places agree (the site moved into the
            // target's coordinates), between the target's outer cell centres (beyond them a
            // lookup clamps to the target's cells, as the corridor terrain's own lookups do).
            let (dx, dy) = (
                target.c0 as f64 * cell,
                (t.height() - target.r1) as f64 * cell,
            );
            for k in 0..200 {
                let (xt, yt) = (
                    0.5 * cell + (k as f64 * 37.3) % ((target.width() - 1) as f64 * cell),
                    (target.height() as f64 - 0.5) * cell
                        - (k as f64 * 53.9) % ((target.height() - 1) as f64 * cell),
                );
                let (a, b) = (f.seen_from(xt, yt), whole.seen_from(xt + dx, yt + dy));
                assert!(
                    a == b || (a - b).abs() < 1e-6,
                    "case {i}: at {xt},{yt}: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn a_target_outside_the_view_or_a_site_off_it_is_an_error() {
        let t = hills();
        let part_w = CellWindow {
            c0: 16,
            r0: 8,
            c1: 60,
            r1: 40,
        };
        let part = crop(&t, part_w);
        let view = FrameView::new(&part, (16, 8), (t.width(), t.height())).unwrap();
        assert!(FrameView::new(&part, (60, 8), (t.width(), t.height())).is_err());
        let site = view.site("s", (1500.0, 2500.0), 10.0, 5000.0, 1.0).unwrap();
        let p = SweepParams::default();
        let outside = CellWindow {
            c0: 40,
            r0: 8,
            c1: 70,
            r1: 30,
        };
        assert!(MaskingField::compute_on(&view, &site, &p, outside).is_err());
        // Off the frame, and on the frame but outside the window built.
        let e = view
            .site("s", (-10.0, 100.0), 10.0, 5000.0, 1.0)
            .unwrap_err();
        assert!(e.to_string().contains("off the map"), "{e}");
        assert!(view.site("s", (4500.0, 100.0), 10.0, 5000.0, 1.0).is_err());
    }

    #[test]
    fn obstacle_window_covers_target_and_threats_within_range() {
        let frame = Frame {
            width: 400,
            height: 300,
            cell_size: 30.0,
            origin_e: 400_000.0,
            origin_n: 3_800_000.0,
            crs: Crs::utm(11, true).unwrap(),
        };
        let target = CellWindow {
            c0: 160,
            r0: 80,
            c1: 240,
            r1: 160,
        };
        // No threats: the target itself.
        assert_eq!(obstacle_window(&frame, target, &[]), target);
        // A threat west of the target, far enough that its range covers only part of it.
        let (x, y) = (20.5 * 30.0, (300.0 - 120.5) * 30.0);
        let w = obstacle_window(&frame, target, &[(x, y, 150.0 * 30.0)]);
        assert_eq!((w.c0, w.r0), (16, 72));
        assert!(w.c1 >= 240 && w.r1 >= 160);
        // Its range square reaches column 20 + 150 + 3 only: the window does not extend past
        // the target on the east.
        assert_eq!(w.c1, 240);
        // A threat out of range of the whole target needs nothing (only its ground is read).
        let w = obstacle_window(&frame, target, &[(x, y, 1000.0)]);
        assert_eq!(w, target);
    }

    #[test]
    fn window_in_frame_inverts_the_window_origin() {
        let cell = 30.0;
        let frame = Frame {
            width: 100,
            height: 80,
            cell_size: cell,
            origin_e: 400_000.0,
            origin_n: 3_800_000.0,
            crs: Crs::utm(11, true).unwrap(),
        };
        // The window [8, 40) x [16, 50): origin at column 8, the bottom at row 50.
        let g = Grid::new(32, 34, 100.0f32);
        let t = Terrain::from_grid(
            g,
            cell,
            400_000.0 + 8.0 * cell,
            3_800_000.0 + (80.0 - 50.0) * cell,
            Crs::utm(11, true).unwrap(),
            "w",
        )
        .unwrap();
        let w = window_in_frame(&t, &frame).unwrap();
        assert_eq!(
            w,
            CellWindow {
                c0: 8,
                r0: 16,
                c1: 40,
                r1: 50
            }
        );
        let off = Terrain::from_grid(
            Grid::new(32, 34, 100.0f32),
            cell,
            400_000.0 + 8.5 * cell,
            3_800_000.0,
            Crs::utm(11, true).unwrap(),
            "w",
        )
        .unwrap();
        assert!(window_in_frame(&off, &frame).is_err());
    }
}
