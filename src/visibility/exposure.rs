//! What a route shows to the threats, and a masking metric that needs no known threats.
//!
//! Routes are measured on their samples resampled every [`crate::metrics::RESAMPLE_M`] metres:
//! a segment counts as exposed to a threat when its end point is seen (as the planners charge
//! a flight element with the field at its end point). Lengths are 3D.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::{Masking, Site, SweepParams, VisibilityError};
use crate::metrics::{RESAMPLE_M, resample};
use crate::plan::{PlanError, Problem, Route};
use crate::progress::NoProgress;
use crate::terrain::Terrain;

/// Exposure of one route to one threat (or to all of them: "seen by any").
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ThreatExposure {
    /// The threat's name (`all` for the total).
    pub name: String,
    /// Length flown while seen (m).
    pub exposed_length_m: f64,
    /// Exposed length / route length.
    pub exposed_fraction: f64,
    /// Longest continuous exposure (m).
    pub longest_exposure_m: f64,
    /// Longest continuous exposure (s) at the aircraft's airspeed.
    pub longest_exposure_s: f64,
}

/// Exposure of a route to every threat, and in total.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RouteExposure {
    /// Per threat, in the order of the [`Masking`].
    pub per_threat: Vec<ThreatExposure>,
    /// Seen by at least one threat.
    pub total: ThreatExposure,
}

fn summarise(name: &str, seg_len: &[f64], seen: &[bool], airspeed: f64) -> ThreatExposure {
    let total: f64 = seg_len.iter().sum();
    let (mut exposed, mut run, mut longest) = (0.0, 0.0, 0.0f64);
    for (&l, &s) in seg_len.iter().zip(seen) {
        if s {
            exposed += l;
            run += l;
            longest = longest.max(run);
        } else {
            run = 0.0;
        }
    }
    ThreatExposure {
        name: name.to_string(),
        exposed_length_m: exposed,
        exposed_fraction: if total > 0.0 { exposed / total } else { 0.0 },
        longest_exposure_m: longest,
        longest_exposure_s: if airspeed > 0.0 {
            longest / airspeed
        } else {
            f64::NAN
        },
    }
}

/// The resampled route: points and the 3D length of the segment ending at each point
/// (0 for the first).
fn points(route: &Route) -> (Vec<[f64; 3]>, Vec<f64>) {
    let p = resample(route, RESAMPLE_M);
    let mut len = vec![0.0; p.len()];
    for i in 1..p.len() {
        let (a, b) = (p[i - 1], p[i]);
        len[i] = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
    }
    (p, len)
}

/// Exposure of `route` to every threat of `masking` (`airspeed_mps` turns lengths into times).
pub fn evaluate(route: &Route, masking: &Masking, airspeed_mps: f64) -> RouteExposure {
    let (p, len) = points(route);
    let mut any = vec![false; p.len()];
    let mut per_threat = Vec::with_capacity(masking.len());
    for f in masking.fields() {
        let seen: Vec<bool> = p.iter().map(|q| f.sees(q[0], q[1], q[2])).collect();
        for (a, &s) in any.iter_mut().zip(&seen) {
            *a |= s;
        }
        per_threat.push(summarise(&f.site().name, &len, &seen, airspeed_mps));
    }
    RouteExposure {
        per_threat,
        total: summarise("all", &len, &any, airspeed_mps),
    }
}

/// Per dense route sample, how many threats see it (for the CSV's `seen_by` column).
pub fn seen_by_per_sample(route: &Route, masking: &Masking) -> Vec<usize> {
    route
        .samples
        .iter()
        .map(|s| masking.seen_count(s.x, s.y, s.z))
        .collect()
}

/// Random ground observers for the threat-free masking metric: `count` sites drawn uniformly
/// (seeded ChaCha8) over valid terrain within `radius_m` of the start–goal segment, each
/// `height_agl_m` above the ground and seeing `radius_m` far. The same start, goal and seed
/// always give the same observers, so every planner of a pair faces the same ones.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RandomObservers {
    /// Number of observers.
    pub count: usize,
    /// Eye height above ground (m).
    pub height_agl_m: f64,
    /// Placement radius around the start–goal segment, and each observer's range (m).
    pub radius_m: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for RandomObservers {
    fn default() -> Self {
        Self {
            count: 32,
            height_agl_m: 10.0,
            radius_m: 20_000.0,
            seed: 13,
        }
    }
}

/// Distance from `p` to the segment `a`–`b`.
fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy)
}

impl RandomObservers {
    /// Checks the parameters (count ≤ 1024, positive radius, height in range).
    pub fn validate(&self) -> Result<(), VisibilityError> {
        if !(1..=1024).contains(&self.count) {
            return Err(VisibilityError::InvalidParameter(format!(
                "random observers: count must be in 1..=1024, got {}",
                self.count
            )));
        }
        if !(self.radius_m.is_finite() && self.radius_m > 0.0 && self.radius_m <= 1e6) {
            return Err(VisibilityError::InvalidParameter(format!(
                "random observers: radius must be in (0, 1000] km, got {} m",
                self.radius_m
            )));
        }
        if !(self.height_agl_m.is_finite() && (0.0..=20_000.0).contains(&self.height_agl_m)) {
            return Err(VisibilityError::InvalidParameter(format!(
                "random observers: height must be in [0, 20000] m, got {}",
                self.height_agl_m
            )));
        }
        Ok(())
    }

    /// Draws the observers for the pair `start`–`goal`. Fewer than `count` come back only
    /// when valid terrain near the segment is too rare to find by rejection sampling.
    pub fn sites(
        &self,
        terrain: &Terrain,
        start: (f64, f64),
        goal: (f64, f64),
    ) -> Result<Vec<Site>, VisibilityError> {
        self.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let (w, h) = terrain.extent();
        let x0 = (start.0.min(goal.0) - self.radius_m).max(0.0);
        let x1 = (start.0.max(goal.0) + self.radius_m).min(w);
        let y0 = (start.1.min(goal.1) - self.radius_m).max(0.0);
        let y1 = (start.1.max(goal.1) + self.radius_m).min(h);
        let mut out = Vec::with_capacity(self.count);
        let mut tries = 0usize;
        while out.len() < self.count && tries < 200 * self.count {
            tries += 1;
            let x = x0 + rng.random::<f64>() * (x1 - x0);
            let y = y0 + rng.random::<f64>() * (y1 - y0);
            if segment_distance((x, y), start, goal) > self.radius_m {
                continue;
            }
            let name = format!("O{}", out.len() + 1);
            if let Ok(s) = Site::new(terrain, &name, x, y, self.height_agl_m, self.radius_m, 1.0) {
                out.push(s);
            }
        }
        Ok(out)
    }

    /// The observers' masking fields for the pair (one sweep each).
    pub fn masking(
        &self,
        terrain: &Terrain,
        start: (f64, f64),
        goal: (f64, f64),
    ) -> Result<Masking, VisibilityError> {
        let sites = self.sites(terrain, start, goal)?;
        Masking::compute(terrain, &sites, &SweepParams::default(), &mut NoProgress)
    }
}

/// The threat-free masking metric: the mean over the observers of `masking` of the fraction of
/// `route` each one sees (0 = hidden from all, 1 = seen everywhere by every observer). `NaN`
/// without observers.
pub fn mean_seen_fraction(route: &Route, masking: &Masking) -> f64 {
    if masking.is_empty() {
        return f64::NAN;
    }
    let e = evaluate(route, masking, 1.0);
    e.per_threat.iter().map(|t| t.exposed_fraction).sum::<f64>() / masking.len() as f64
}

/// Default cost per metre flown while seen, per unit of threat weight (equivalent metres).
/// Chosen by measurement on the scenario pairs (`docs/MASKING.md`, `docs/DECISIONS.md`): at 20
/// the search ran out of its budget on most pairs with ridge threats and the routes detoured
/// by up to 44 %; at 5 it finishes on more pairs with shorter detours.
pub const DEFAULT_W_EXPOSURE: f64 = 5.0;

/// Under `--avoid-detection` a point counts as seen from this far (m) below the masking
/// altitude: a margin for the lookup's tolerance against the oracle (see `docs/MASKING.md`).
pub const AVOID_MARGIN_M: f64 = 10.0;

/// The planners' shared start/goal checks under threats: the weight is valid, and under
/// `--avoid-detection` neither endpoint is seen and a hidden corridor joins them (else
/// [`PlanError::NoRoute`] naming the reason).
pub fn check_endpoints(
    problem: &Problem<'_>,
    start: (f64, f64, f64),
    goal: (f64, f64, f64),
) -> Result<(), PlanError> {
    let Some(e) = problem.exposure else {
        return Ok(());
    };
    e.validate()
        .map_err(|x| PlanError::InvalidParameter(x.to_string()))?;
    if !e.avoid {
        return Ok(());
    }
    for (p, what) in [(start, "start"), (goal, "goal")] {
        if let Some(why) = e.endpoint_violation(p.0, p.1, p.2) {
            return Err(PlanError::NoRoute(format!(
                "detection cannot be avoided: the {what} {why}"
            )));
        }
    }
    let margin = problem.aircraft.safety_margin_m;
    if !e.hidden_corridor(
        problem.terrain,
        margin,
        (start.0, start.1),
        (goal.0, goal.1),
    ) {
        return Err(PlanError::NoRoute(format!(
            "detection cannot be avoided: every way from the start to the goal crosses ground that a threat sees even {margin:.0} m above the terrain (the safety margin)"
        )));
    }
    Ok(())
}

/// The threats of a planning problem: the exposure term of the default objective and the
/// optional hard constraint.
///
/// The term adds `w_exposure · Σ weight(t)` over the threats `t` that see the position, per
/// metre flown (horizontal), to the default objective. It is ≥ 0; Hybrid A\*'s 2D cost-to-go
/// adds a per-cell lower bound of it ([`crate::visibility::bound`]), so the heuristic knows the
/// threats and stays admissible.
#[derive(Debug, Clone, Copy)]
pub struct ExposureTerm<'a> {
    /// The threats' masking fields.
    pub masking: &'a Masking,
    /// Cost per metre flown while seen, per unit of threat weight (≥ 0).
    pub w_exposure: f64,
    /// Hard constraint: no position of the route may be seen (`--avoid-detection`).
    pub avoid: bool,
}

impl<'a> ExposureTerm<'a> {
    /// The exposure term with the default weight and no hard constraint.
    pub fn new(masking: &'a Masking) -> Self {
        Self {
            masking,
            w_exposure: DEFAULT_W_EXPOSURE,
            avoid: false,
        }
    }

    /// Everything the term's costs depend on besides the terrain, as bits: the weight, the
    /// hard-constraint flag and every field's [`MaskingField::identity`](super::MaskingField::identity),
    /// in order. Equal fingerprints on one terrain mean equal terms.
    pub fn fingerprint(&self) -> Vec<u64> {
        let mut v = Vec::with_capacity(2 + 7 * self.masking.len());
        v.push(self.w_exposure.to_bits());
        v.push(u64::from(self.avoid));
        for f in self.masking.fields() {
            v.extend_from_slice(&f.identity());
        }
        v
    }

    /// Checks the weight.
    pub fn validate(&self) -> Result<(), VisibilityError> {
        if !(self.w_exposure.is_finite() && self.w_exposure >= 0.0) {
            return Err(VisibilityError::InvalidParameter(format!(
                "w_exposure must be finite and >= 0, got {}",
                self.w_exposure
            )));
        }
        Ok(())
    }

    /// Cost of flying `ds` horizontal metres at `(x, y, z)`; `None` when the position is seen
    /// and detection must be avoided.
    #[inline]
    pub fn element(&self, x: f64, y: f64, z: f64, ds: f64) -> Option<f64> {
        if self.avoid {
            return (!self.masking.any_sees(x, y, z + AVOID_MARGIN_M)).then_some(0.0);
        }
        if self.w_exposure == 0.0 {
            return Some(0.0);
        }
        Some(self.w_exposure * self.masking.seen_weight(x, y, z) * ds)
    }

    /// Per threat, in the masking's order, the altitude from which it sees the vertical through
    /// `(x, y)` ([`MaskingField::seen_from`](super::MaskingField::seen_from)) into `out`
    /// (resized to the number of threats), for [`ExposureTerm::element_from`].
    #[inline]
    pub fn seen_from(&self, x: f64, y: f64, out: &mut Vec<f64>) {
        out.clear();
        out.extend(self.masking.fields().iter().map(|f| f.seen_from(x, y)));
    }

    /// [`ExposureTerm::element`] at altitude `z` over a point whose
    /// [`ExposureTerm::seen_from`] altitudes are `seen_from`: the same value, bit for bit
    /// (the same threats seen, their weights summed in the same order), without looking the
    /// fields up again — for a planner that tries several altitudes over the same points.
    #[inline]
    pub fn element_from(&self, seen_from: &[f64], z: f64, ds: f64) -> Option<f64> {
        if self.avoid {
            let z = z + AVOID_MARGIN_M;
            return (!seen_from.iter().any(|&m| z >= m)).then_some(0.0);
        }
        if self.w_exposure == 0.0 {
            return Some(0.0);
        }
        let w: f64 = self
            .masking
            .fields()
            .iter()
            .zip(seen_from)
            .filter(|&(_, &m)| z >= m)
            .map(|(f, _)| f.site().weight)
            .sum();
        Some(self.w_exposure * w * ds)
    }

    /// Why `(x, y, z)` may not be used as an endpoint under the hard constraint (`is seen by`
    /// and the names of the threats that see it), or `None`.
    pub fn endpoint_violation(&self, x: f64, y: f64, z: f64) -> Option<String> {
        if !self.avoid {
            return None;
        }
        let names: Vec<&str> = self
            .masking
            .fields()
            .iter()
            .filter(|f| f.sees(x, y, z + AVOID_MARGIN_M))
            .map(|f| f.site().name.as_str())
            .collect();
        (!names.is_empty()).then(|| format!("is seen by {}", names.join(", ")))
    }

    /// Under the hard constraint, whether `start` and `goal` are joined through cells whose
    /// lowest flyable altitude (terrain + `margin`) is hidden from every threat (8-connected
    /// flood fill over the cell centres). Since a threat that sees an altitude sees everything
    /// above it, `false` means no hidden route exists (at cell resolution).
    pub fn hidden_corridor(
        &self,
        terrain: &Terrain,
        margin: f64,
        start: (f64, f64),
        goal: (f64, f64),
    ) -> bool {
        let (w, h) = (terrain.width(), terrain.height());
        let (Some(s), Some(g)) = (
            terrain.cell_of(start.0, start.1),
            terrain.cell_of(goal.0, goal.1),
        ) else {
            return false;
        };
        // A cell is open when the lowest flyable altitude there is hidden from every threat:
        // below every field's mask (or out of its range).
        let open = |c: usize, r: usize| -> bool {
            let z = f64::from(*terrain.elevation().at(c, r));
            if !z.is_finite() {
                return false;
            }
            let (x, y) = terrain.cell_center(c, r);
            !self.masking.any_sees(x, y, z + margin + AVOID_MARGIN_M)
        };
        let mut seen = vec![false; w * h];
        let mut stack = vec![s];
        seen[s.1 * w + s.0] = true;
        while let Some((c, r)) = stack.pop() {
            if (c, r) == g {
                return true;
            }
            for dr in -1i64..=1 {
                for dc in -1i64..=1 {
                    let (cc, rr) = (c as i64 + dc, r as i64 + dr);
                    if cc < 0 || rr < 0 || cc >= w as i64 || rr >= h as i64 {
                        continue;
                    }
                    let (cu, ru) = (cc as usize, rr as usize);
                    if !seen[ru * w + cu] && ((cu, ru) == g || open(cu, ru)) {
                        seen[ru * w + cu] = true;
                        stack.push((cu, ru));
                    }
                }
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_and_fractions() {
        let len = [0.0, 10.0, 10.0, 10.0, 10.0, 10.0];
        let seen = [false, true, true, false, true, false];
        let e = summarise("t", &len, &seen, 5.0);
        assert_eq!(e.exposed_length_m, 30.0);
        assert!((e.exposed_fraction - 0.6).abs() < 1e-12);
        assert_eq!(e.longest_exposure_m, 20.0);
        assert_eq!(e.longest_exposure_s, 4.0);
    }

    #[test]
    fn element_from_cached_lookups_equals_element() {
        let t = Terrain::from_fn(60, 50, 50.0, "bumpy", |x, y| {
            300.0 + 90.0 * (x / 230.0).sin() * (y / 190.0).cos() + 0.04 * y
        })
        .unwrap();
        let sites = [
            Site::new(&t, "a", 700.0, 600.0, 12.0, 1500.0, 1.0).unwrap(),
            Site::new(&t, "b", 2100.0, 1800.0, 5.0, 900.0, 2.5).unwrap(),
            Site::new(&t, "c", 1500.0, 1100.0, 30.0, 20_000.0, 0.75).unwrap(),
        ];
        let m = Masking::compute(&t, &sites, &SweepParams::default(), &mut NoProgress).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut buf = Vec::new();
        let (mut seen, mut hidden) = (0, 0);
        for avoid in [false, true] {
            for w_exposure in [0.0, 5.0] {
                let e = ExposureTerm {
                    masking: &m,
                    w_exposure,
                    avoid,
                };
                for _ in 0..3000 {
                    let x = rng.random::<f64>() * 3000.0;
                    let y = rng.random::<f64>() * 2500.0;
                    let g = t.elevation_at(x, y).unwrap();
                    e.seen_from(x, y, &mut buf);
                    assert_eq!(buf.len(), 3);
                    for dz in [0.0, 20.0, 60.0, 150.0, 400.0] {
                        let z = g + dz;
                        let want = e.element(x, y, z, 7.5);
                        assert_eq!(e.element_from(&buf, z, 7.5), want, "{x} {y} {z}");
                        match want {
                            Some(v) if v > 0.0 => seen += 1,
                            None => seen += 1,
                            _ => hidden += 1,
                        }
                    }
                }
            }
        }
        // Both outcomes occur (the test compares something).
        assert!(seen > 1000 && hidden > 1000, "{seen} {hidden}");
    }

    #[test]
    fn observers_are_seeded_and_near_the_segment() {
        let t = Terrain::from_fn(200, 200, 100.0, "flat", |_, _| 10.0).unwrap();
        let o = RandomObservers {
            radius_m: 3000.0,
            ..RandomObservers::default()
        };
        let a = o.sites(&t, (5000.0, 5000.0), (15000.0, 5000.0)).unwrap();
        let b = o.sites(&t, (5000.0, 5000.0), (15000.0, 5000.0)).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.len(), 32);
        for s in &a {
            assert!(segment_distance((s.x, s.y), (5000.0, 5000.0), (15000.0, 5000.0)) <= 3000.0);
        }
    }
}
