//! The valley detector's parameters as flags, shared by `valleys` and `plan` (one struct, so
//! both commands take the same `--sigma-m`, `--min-curvature`, … with the same defaults).

use thalweg::valley::curvature::CurvatureParams;
use thalweg::valley::flow::FlowParams;
use thalweg::valley::obstruction::ObstructionParams;
use thalweg::valley::{Combine, Method, ValleyParams};

/// How `combined` merges the detectors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CombineArg {
    /// Any detector.
    Union,
    /// All three detectors.
    Intersection,
    /// At least --votes detectors.
    Vote,
}

/// Detector parameters (the method itself is chosen by each command's own flag).
#[derive(Debug, Clone, clap::Args)]
pub struct DetectorArgs {
    /// Curvature: Gaussian smoothing scale (m).
    #[arg(long, value_name = "M", allow_negative_numbers = true,
          default_value_t = CurvatureParams::default().sigma_m)]
    pub sigma_m: f64,
    /// Curvature: noise threshold on k_max (1/m).
    #[arg(long, value_name = "PER_M", allow_negative_numbers = true,
          default_value_t = CurvatureParams::default().min_curvature_per_m)]
    pub min_curvature: f64,
    /// Obstruction: height of the probe point above the terrain (m).
    #[arg(long, value_name = "M", allow_negative_numbers = true,
          default_value_t = ObstructionParams::default().clearance_m)]
    pub clearance_m: f64,
    /// Obstruction: largest lateral probe distance (m).
    #[arg(long, value_name = "M", allow_negative_numbers = true,
          default_value_t = ObstructionParams::default().radius_m)]
    pub radius_m: f64,
    /// Obstruction: probe spacing (m; default the cell size).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub step_m: Option<f64>,
    /// Obstruction: headings per cell, evenly spaced over 360°.
    #[arg(long, value_name = "N", default_value_t = ObstructionParams::default().headings)]
    pub headings: usize,
    /// Obstruction: keep the literal band of Eq. 9 (no lowest-point-of-the-section refinement).
    #[arg(long)]
    pub no_lateral_minimum: bool,
    /// Flow: contributing area from which a cell is a thalweg (km²).
    #[arg(long, value_name = "KM2", allow_negative_numbers = true,
          default_value_t = FlowParams::default().min_area_km2)]
    pub min_area_km2: f64,
    /// Combined: rule.
    #[arg(long, value_enum, default_value = "vote")]
    pub combine: CombineArg,
    /// Combined: detectors that must agree for `--combine vote`.
    #[arg(long, value_name = "N", default_value_t = 2)]
    pub votes: u8,
}

impl DetectorArgs {
    /// The detection parameters for `method` from the flags.
    pub fn params(&self, method: Method) -> ValleyParams {
        ValleyParams {
            method,
            curvature: CurvatureParams {
                sigma_m: self.sigma_m,
                min_curvature_per_m: self.min_curvature,
            },
            obstruction: ObstructionParams {
                clearance_m: self.clearance_m,
                radius_m: self.radius_m,
                step_m: self.step_m,
                headings: self.headings,
                lateral_minimum: !self.no_lateral_minimum,
            },
            flow: FlowParams {
                min_area_km2: self.min_area_km2,
            },
            combine: match self.combine {
                CombineArg::Union => Combine::Union,
                CombineArg::Intersection => Combine::Intersection,
                CombineArg::Vote => Combine::Vote(self.votes),
            },
            combine_tolerance_cells: None,
        }
    }
}
