//! Comparison tables like the paper's Tables 1–7 — Method | Average Elevation (m) | Path
//! Length (m) | Valley Point Deviation (m) | Time Cost (s) — plus preprocessing time and the
//! flyability columns (flyable, min clearance, min turn radius, max climb), as Markdown, CSV
//! and JSON. A planner that found no route appears as a row whose outcome (e.g.
//! `no route: …`, `stuck in a local minimum: …`) stands in for the numbers.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::runner::{Outcome, PairResult};
use crate::plan::bounds::LowerBounds;

/// One row: one planner on one pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// Planner name.
    pub method: String,
    /// `"ok"` or the failure message.
    pub outcome: String,
    /// Average flight elevation MSL (m).
    pub avg_elevation_m: Option<f64>,
    /// 3D path length (m).
    pub length_m: Option<f64>,
    /// Mean valley-point deviation (m).
    pub valley_deviation_m: Option<f64>,
    /// Median time cost (s), preprocessing excluded.
    pub time_s: Option<f64>,
    /// Median preprocessing time (s).
    pub preprocess_s: Option<f64>,
    /// Flyability verdict.
    pub flyable: Option<bool>,
    /// The worst violation, if not flyable.
    pub violation: Option<String>,
    /// Minimum clearance above terrain (m).
    pub min_clearance_m: Option<f64>,
    /// Minimum turn radius (m); `None` also for a straight route (infinite radius).
    pub min_turn_radius_m: Option<f64>,
    /// Steepest climb (degrees).
    pub max_climb_deg: Option<f64>,
    /// Default-objective cost of the route recomputed from its samples.
    pub cost: Option<f64>,
    /// The planner's bound on the optimum of its explored lattice, if any.
    pub bound: Option<f64>,
    /// Mean fraction of the route seen by the pair's random ground observers.
    pub observer_seen_fraction: Option<f64>,
    /// Length seen by any threat (m), when the problem has threats.
    pub exposed_length_m: Option<f64>,
    /// Fraction of the route seen by any threat.
    pub exposed_fraction: Option<f64>,
    /// Longest continuous exposure to any threat (s at the airspeed).
    pub longest_exposure_s: Option<f64>,
}

/// The table of one pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairTable {
    /// Scenario name.
    pub scenario: String,
    /// Pair name.
    pub pair: String,
    /// Straight-line start–goal distance (m).
    pub distance_m: f64,
    /// Repeats asked for.
    pub repeats: usize,
    /// One row per planner.
    pub rows: Vec<Row>,
    /// Lower bounds of the pair's problem.
    pub bounds: LowerBounds,
    /// The random ground observers behind [`Row::observer_seen_fraction`].
    pub observers: Option<crate::visibility::exposure::RandomObservers>,
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl PairTable {
    /// The table of one pair's results.
    pub fn from_result(scenario: &str, repeats: usize, result: &PairResult) -> Self {
        let rows = result
            .runs
            .iter()
            .map(|r| match &r.outcome {
                Outcome::Route { metrics: m, .. } => {
                    let f = &m.flyability;
                    Row {
                        method: r.planner.clone(),
                        outcome: "ok".into(),
                        avg_elevation_m: finite(m.avg_elevation_m),
                        length_m: finite(m.length_m),
                        valley_deviation_m: finite(m.valley_deviation_m),
                        time_s: Some(r.time_s),
                        preprocess_s: Some(r.preprocess_time_s),
                        flyable: Some(f.flyable),
                        violation: f.worst_violation.map(str::to_string),
                        min_clearance_m: finite(f.min_clearance_m),
                        min_turn_radius_m: finite(f.min_turn_radius_m),
                        max_climb_deg: finite(f.max_climb_deg),
                        cost: r.cost,
                        bound: r.bound,
                        observer_seen_fraction: r.observer_seen_fraction,
                        exposed_length_m: r.exposure.as_ref().map(|e| e.exposed_length_m),
                        exposed_fraction: r.exposure.as_ref().map(|e| e.exposed_fraction),
                        longest_exposure_s: r.exposure.as_ref().map(|e| e.longest_exposure_s),
                    }
                }
                Outcome::Failed { message, .. } => Row {
                    method: r.planner.clone(),
                    outcome: message.clone(),
                    avg_elevation_m: None,
                    length_m: None,
                    valley_deviation_m: None,
                    time_s: Some(r.time_s),
                    preprocess_s: None,
                    flyable: None,
                    violation: None,
                    min_clearance_m: None,
                    min_turn_radius_m: None,
                    max_climb_deg: None,
                    cost: None,
                    bound: None,
                    observer_seen_fraction: None,
                    exposed_length_m: None,
                    exposed_fraction: None,
                    longest_exposure_s: None,
                },
            })
            .collect();
        Self {
            scenario: scenario.to_string(),
            pair: result.pair.clone(),
            distance_m: result.distance_m,
            repeats,
            rows,
            bounds: result.bounds,
            observers: result.observers,
        }
    }

    /// Markdown: a heading line and a pipe table.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "### {} / {} (straight-line distance {:.0} m, median of {} run{})\n\n",
            self.scenario,
            self.pair,
            self.distance_m,
            self.repeats,
            if self.repeats == 1 { "" } else { "s" }
        );
        let (lb_h, lb_2d) = (self.bounds.heuristic, self.bounds.dijkstra_valley);
        s.push_str(&format!(
            "Lower bounds on the cost (default objective): admissible heuristic at the start \
             **{}**; `dijkstra-valley` 2D optimum {} (no kinematics, a reference).\n\n",
            fmt(lb_h, 0),
            fmt(lb_2d, 0)
        ));
        s.push_str(
            "| Method | Average Elevation (m) | Path Length (m) | Valley Point Deviation (m) \
             | Time Cost (s) | Preprocessing (s) | Flyable | Min Clearance (m) \
             | Min Turn Radius (m) | Max Climb (°) | Cost | Cost / h(start) | Cost / 2D opt. \
             | Cost / lattice bound | Seen by Observers |",
        );
        let threats = self.rows.iter().any(|r| r.exposed_length_m.is_some());
        if threats {
            s.push_str(" Exposed Length (m) | Exposed Fraction | Longest Exposure (s) |");
        }
        s.push_str("\n|---|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|");
        if threats {
            s.push_str("---:|---:|---:|");
        }
        s.push('\n');
        let extra = |r: &Row| {
            let mut e = format!(" {} |", fmt(r.observer_seen_fraction, 4));
            if threats {
                e.push_str(&format!(
                    " {} | {} | {} |",
                    fmt(r.exposed_length_m, 0),
                    fmt(r.exposed_fraction, 3),
                    fmt(r.longest_exposure_s, 1)
                ));
            }
            e
        };
        for r in &self.rows {
            if r.outcome != "ok" {
                s.push_str(&format!(
                    "| {} | {} | | | {} | | | | | | | | | |{}\n",
                    md_escape(&r.method),
                    md_escape(&r.outcome),
                    fmt(r.time_s, 3),
                    extra(r)
                ));
                continue;
            }
            let flyable = match (r.flyable, &r.violation) {
                (Some(true), _) => "yes".to_string(),
                (Some(false), Some(v)) => format!("no: {}", md_escape(v)),
                (Some(false), None) => "no".to_string(),
                (None, _) => String::new(),
            };
            let radius = match r.min_turn_radius_m {
                Some(v) => format!("{v:.0}"),
                None => "∞".to_string(),
            };
            let ratio = |lb: Option<f64>| match (r.cost, lb) {
                (Some(c), Some(b)) if b > 0.0 => format!("{:.3}", c / b),
                _ => String::new(),
            };
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |{}\n",
                md_escape(&r.method),
                fmt(r.avg_elevation_m, 1),
                fmt(r.length_m, 0),
                fmt(r.valley_deviation_m, 1),
                fmt(r.time_s, 3),
                fmt(r.preprocess_s, 3),
                flyable,
                fmt(r.min_clearance_m, 1),
                radius,
                fmt(r.max_climb_deg, 1),
                fmt(r.cost, 0),
                ratio(lb_h),
                ratio(lb_2d),
                ratio(r.bound),
                extra(r),
            ));
        }
        if let Some(o) = &self.observers {
            s.push_str(&format!(
                "\nSeen by Observers: mean fraction of the route seen by {} random ground observers \
                 {:.0} m above the terrain, placed uniformly within {:.0} km of the start–goal \
                 segment and seeing {:.0} km far (seed {}; the same for every planner).\n",
                o.count,
                o.height_agl_m,
                o.radius_m / 1000.0,
                o.radius_m / 1000.0,
                o.seed
            ));
        }
        s
    }

    /// CSV header row.
    pub const CSV_HEADER: &'static str = "scenario,pair,distance_m,method,outcome,avg_elevation_m,\
length_m,valley_deviation_m,time_s,preprocess_s,flyable,violation,min_clearance_m,\
min_turn_radius_m,max_climb_deg,cost,lattice_bound,lower_bound_heuristic,dijkstra_valley_cost,\
observer_seen_fraction,exposed_length_m,exposed_fraction,longest_exposure_s";

    /// CSV rows without the header.
    pub fn csv_rows(&self) -> String {
        let mut s = String::new();
        for r in &self.rows {
            let fields = [
                csv_field(&self.scenario),
                csv_field(&self.pair),
                format!("{:.1}", self.distance_m),
                csv_field(&r.method),
                csv_field(&r.outcome),
                fmt(r.avg_elevation_m, 3),
                fmt(r.length_m, 3),
                fmt(r.valley_deviation_m, 3),
                fmt(r.time_s, 6),
                fmt(r.preprocess_s, 6),
                r.flyable.map(|b| b.to_string()).unwrap_or_default(),
                csv_field(r.violation.as_deref().unwrap_or("")),
                fmt(r.min_clearance_m, 3),
                fmt(r.min_turn_radius_m, 3),
                fmt(r.max_climb_deg, 3),
                fmt(r.cost, 3),
                fmt(r.bound, 3),
                fmt(self.bounds.heuristic, 3),
                fmt(self.bounds.dijkstra_valley, 3),
                fmt(r.observer_seen_fraction, 6),
                fmt(r.exposed_length_m, 3),
                fmt(r.exposed_fraction, 6),
                fmt(r.longest_exposure_s, 3),
            ];
            s.push_str(&fields.join(","));
            s.push('\n');
        }
        s
    }

    /// CSV with a header row.
    pub fn to_csv(&self) -> String {
        format!("{}\n{}", Self::CSV_HEADER, self.csv_rows())
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("tables serialise")
    }
}

/// All pairs of a scenario plus the shared preprocessing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// DEM file.
    pub dem: String,
    /// Workspace size in cells `(width, height)` and cell size (m).
    pub workspace_cells: (usize, usize),
    /// Workspace cell size (m).
    pub cell_size_m: f64,
    /// Time to build the workspace (s).
    pub terrain_time_s: f64,
    /// Time to build the valley map (s), shared by all planners.
    pub valley_time_s: f64,
    /// Total wall time of the planning matrix (s).
    pub matrix_time_s: f64,
    /// Per-pair tables.
    pub tables: Vec<PairTable>,
}

impl Summary {
    /// Markdown: the shared preprocessing, then every pair's table.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "## Scenario {}\n\nWorkspace `{}`: {} x {} cells of {:.1} m. Preprocessing (shared by \
             all planners): workspace {:.2} s, valley map {:.2} s. Planning matrix: {:.2} s.\n\n",
            self.scenario,
            self.dem,
            self.workspace_cells.0,
            self.workspace_cells.1,
            self.cell_size_m,
            self.terrain_time_s,
            self.valley_time_s,
            self.matrix_time_s
        );
        for t in &self.tables {
            s.push_str(&t.to_markdown());
            s.push('\n');
        }
        s
    }

    /// CSV of every pair's rows under one header.
    pub fn to_csv(&self) -> String {
        let mut s = format!("{}\n", PairTable::CSV_HEADER);
        for t in &self.tables {
            s.push_str(&t.csv_rows());
        }
        s
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("summaries serialise")
    }

    /// Writes every table into `dir` (created if needed): `<pair>.md`, `<pair>.csv`,
    /// `<pair>.json` per pair and `summary.md`, `summary.csv`, `summary.json`. Returns the
    /// files written.
    pub fn write_dir(&self, dir: &Path) -> std::io::Result<Vec<PathBuf>> {
        std::fs::create_dir_all(dir)?;
        let mut files = Vec::with_capacity(3 * self.tables.len() + 3);
        let mut put = |name: String, text: String| -> std::io::Result<()> {
            let p = dir.join(name);
            crate::atomic::write(&p, text)?;
            files.push(p);
            Ok(())
        };
        for t in &self.tables {
            put(format!("{}.md", t.pair), t.to_markdown())?;
            put(format!("{}.csv", t.pair), t.to_csv())?;
            put(format!("{}.json", t.pair), t.to_json())?;
        }
        put("summary.md".into(), self.to_markdown())?;
        put("summary.csv".into(), self.to_csv())?;
        put("summary.json".into(), self.to_json())?;
        Ok(files)
    }
}

fn fmt(v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.decimals$}"),
        _ => String::new(),
    }
}

fn md_escape(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_quoting_and_markdown_escaping() {
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(csv_field("plain"), "plain");
        assert_eq!(md_escape("a|b\nc"), "a\\|b c");
        assert_eq!(fmt(Some(f64::INFINITY), 1), "");
        assert_eq!(fmt(Some(1.25), 1), "1.2");
    }
}
