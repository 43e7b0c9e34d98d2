//! The valley detector's parameters as flags, shared by `valleys`, `plan` and `compare` (one
//! struct, so the commands take the same `--sigma-m`, `--min-curvature`, … with the same
//! defaults). Every flag is optional: an absent flag keeps the library default
//! ([`ValleyParams::default`]) or, for `compare`, the scenario's `[valley]` value.

use anyhow::bail;
use thalweg::valley::{Combine, Method, ValleyParams};

/// How `combined` merges the detectors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CombineArg {
    /// Any detector.
    Union,
    /// All weighted detectors.
    Intersection,
    /// Supporting weight at least --votes.
    Vote,
}

/// Detector parameters (the method itself is chosen by each command's own flag).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct DetectorArgs {
    /// Curvature: Gaussian smoothing scale (m) [default: 250].
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub sigma_m: Option<f64>,
    /// Curvature: noise threshold on k_max (1/m) [default: 0.0005].
    #[arg(long, value_name = "PER_M", allow_negative_numbers = true)]
    pub min_curvature: Option<f64>,
    /// Obstruction: height of the probe point above the terrain (m) [default: 100].
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub clearance_m: Option<f64>,
    /// Obstruction: largest lateral probe distance (m) [default: 1000].
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub radius_m: Option<f64>,
    /// Obstruction: probe spacing (m) [default: the cell size].
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub step_m: Option<f64>,
    /// Obstruction: headings per cell, evenly spaced over 360° [default: 8].
    #[arg(long, value_name = "N")]
    pub headings: Option<usize>,
    /// Obstruction: keep the literal band of Eq. 9 (no lowest-point-of-the-section refinement).
    #[arg(long)]
    pub no_lateral_minimum: bool,
    /// Flow: contributing area from which a cell is a thalweg (km²) [default: 1].
    #[arg(long, value_name = "KM2", allow_negative_numbers = true)]
    pub min_area_km2: Option<f64>,
    /// Combined: rule [default: vote].
    #[arg(long, value_enum)]
    pub combine: Option<CombineArg>,
    /// Combined: supporting weight needed for `--combine vote` [default: 2].
    #[arg(long, value_name = "N")]
    pub votes: Option<u8>,
    /// Combined: weights of curvature, obstruction and flow, 0-3 each (0 = not used)
    /// [default: 1,1,2].
    #[arg(long, value_delimiter = ',', value_name = "C,O,F")]
    pub combine_weights: Option<Vec<u8>>,
}

impl DetectorArgs {
    /// The detection parameters for `method`: the library defaults with the given flags.
    pub fn params(&self, method: Method) -> anyhow::Result<ValleyParams> {
        let mut p = ValleyParams {
            method,
            ..ValleyParams::default()
        };
        self.apply(&mut p)?;
        Ok(p)
    }

    /// Overrides the fields of `p` whose flags were given.
    pub fn apply(&self, p: &mut ValleyParams) -> anyhow::Result<()> {
        if let Some(v) = self.sigma_m {
            p.curvature.sigma_m = v;
        }
        if let Some(v) = self.min_curvature {
            p.curvature.min_curvature_per_m = v;
        }
        if let Some(v) = self.clearance_m {
            p.obstruction.clearance_m = v;
        }
        if let Some(v) = self.radius_m {
            p.obstruction.radius_m = v;
        }
        if self.step_m.is_some() {
            p.obstruction.step_m = self.step_m;
        }
        if let Some(v) = self.headings {
            p.obstruction.headings = v;
        }
        if self.no_lateral_minimum {
            p.obstruction.lateral_minimum = false;
        }
        if let Some(v) = self.min_area_km2 {
            p.flow.min_area_km2 = v;
        }
        match (self.combine, self.votes) {
            (Some(CombineArg::Union), _) => p.combine = Combine::Union,
            (Some(CombineArg::Intersection), _) => p.combine = Combine::Intersection,
            (Some(CombineArg::Vote), v) => p.combine = Combine::Vote(v.unwrap_or(2)),
            (None, Some(v)) => p.combine = Combine::Vote(v),
            (None, None) => {}
        }
        if let Some(w) = &self.combine_weights {
            let Ok(w) = <[u8; 3]>::try_from(w.as_slice()) else {
                bail!(
                    "--combine-weights takes three weights (curvature, obstruction, flow), got {}",
                    w.len()
                );
            };
            p.combine_weights = Some(w);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_flags_give_the_library_defaults() {
        for m in [
            Method::Curvature,
            Method::Obstruction,
            Method::Flow,
            Method::Combined,
        ] {
            let p = DetectorArgs::default().params(m).unwrap();
            assert_eq!(
                p,
                ValleyParams {
                    method: m,
                    ..ValleyParams::default()
                }
            );
        }
        // The defaults the help text states.
        let d = ValleyParams::default();
        assert_eq!(d.curvature.sigma_m, 250.0);
        assert_eq!(d.curvature.min_curvature_per_m, 5e-4);
        assert_eq!(d.obstruction.clearance_m, 100.0);
        assert_eq!(d.obstruction.radius_m, 1000.0);
        assert_eq!(d.obstruction.step_m, None);
        assert_eq!(d.obstruction.headings, 8);
        assert_eq!(d.flow.min_area_km2, 1.0);
        assert_eq!(d.combine, Combine::Vote(2));
        assert_eq!(d.weights(), [1, 1, 2]);
    }

    #[test]
    fn given_flags_override_and_others_are_kept() {
        let mut p = ValleyParams::default();
        p.curvature.min_curvature_per_m = 5e-5;
        let a = DetectorArgs {
            min_area_km2: Some(0.5),
            votes: Some(3),
            combine_weights: Some(vec![1, 0, 2]),
            ..DetectorArgs::default()
        };
        a.apply(&mut p).unwrap();
        assert_eq!(p.curvature.min_curvature_per_m, 5e-5);
        assert_eq!(p.flow.min_area_km2, 0.5);
        assert_eq!(p.combine, Combine::Vote(3));
        assert_eq!(p.combine_weights, Some([1, 0, 2]));
        let bad = DetectorArgs {
            combine_weights: Some(vec![1, 2]),
            ..DetectorArgs::default()
        };
        assert!(bad.params(Method::Combined).is_err());
    }
}
