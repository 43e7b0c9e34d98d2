//! Budgets that bind (issue 10, item 10): the whole-call time budget (`--max-time`, a
//! [`thalweg::budget::Timed`] progress) and the memory budget (`--max-memory`, an estimate
//! checked before the workspace is built, which must bound the measured peak).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use thalweg::budget::{Deadline, Timed};
use thalweg::dem::{Dem, DemFormat};
use thalweg::grid::{Crs, GeoTransform, Grid, PixelIs};
use thalweg::plan::{PlanError, Planner, Problem};
use thalweg::progress::NoProgress;
use thalweg::terrain::synthetic::{self, SyntheticParams};
use thalweg::terrain::{Terrain, TerrainError, TerrainParams};
use thalweg::valley::{self, ValleyError, ValleyParams};

use super::common::{dem, thalweg};

/// A synthetic SRTM3 tile (1201 x 1201 big-endian int16, ridges and valleys) named N10E010.
fn synthetic_hgt(dir: &Path) -> PathBuf {
    let n = 1201usize;
    let mut bytes = Vec::with_capacity(n * n * 2);
    for r in 0..n {
        for c in 0..n {
            let (x, y) = (c as f64 / 40.0, r as f64 / 55.0);
            let z = 600.0 + 250.0 * x.sin() * y.cos() + 120.0 * (0.3 * x + 0.7 * y).sin();
            bytes.extend_from_slice(&(z as i16).to_be_bytes());
        }
    }
    let p = dir.join("N10E010.hgt");
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Runs `cmd`, returning its exit code, stderr and peak resident memory (bytes).
///
/// The peak comes from `wait4`'s `ru_maxrss`, but not of a child of this process: Linux
/// carries the resident high-water mark of the memory a process had *before* `exec` into its
/// `ru_maxrss`, and a child spawned from the test process starts from the test process's own
/// memory (hundreds of MiB while other tests run beside it). So the test binary re-runs itself
/// as a small launcher ([`peak_launcher`]), which spawns `cmd` and reports `cmd`'s
/// `ru_maxrss`: that starts from the launcher's few MiB (an overestimate by at most that).
pub(crate) fn run_with_peak(cmd: &mut Command) -> (i32, String, u64) {
    let spec = serde_json::json!({
        "program": cmd.get_program().to_string_lossy(),
        "args": cmd.get_args().map(|a| a.to_string_lossy().into_owned()).collect::<Vec<_>>(),
        "envs": cmd
            .get_envs()
            .map(|(k, v)| (k.to_string_lossy().into_owned(), v.map(|v| v.to_string_lossy().into_owned())))
            .collect::<Vec<_>>(),
        "dir": cmd.get_current_dir().map(|d| d.to_string_lossy().into_owned()),
    });
    let out = Command::new(std::env::current_exe().expect("test binary"))
        .args([
            "--exact",
            "it::budget::peak_launcher",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env(LAUNCH, spec.to_string())
        .stdin(Stdio::null())
        .output()
        .expect("run the launcher");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .find_map(|l| l.split_once("PEAK {").map(|(_, r)| r))
        .unwrap_or_else(|| panic!("launcher gave no result: {stdout}"));
    let v: serde_json::Value = serde_json::from_str(&format!("{{{line}")).expect("launcher result");
    assert!(
        v["exited"].as_bool() == Some(true),
        "thalweg did not exit normally: {}",
        v["stderr"]
    );
    (
        v["code"].as_i64().expect("code") as i32,
        v["stderr"].as_str().unwrap_or_default().to_string(),
        v["maxrss"].as_u64().expect("maxrss"),
    )
}

/// Environment variable that makes [`peak_launcher`] launch a command (JSON spec).
const LAUNCH: &str = "THALWEG_TEST_PEAK_LAUNCH";

/// Without [`LAUNCH`] in the environment, nothing. With it (set only by [`run_with_peak`]),
/// runs the command it describes and prints `PEAK {json}`: exit code, stderr and its peak
/// resident memory (bytes, `wait4`'s `ru_maxrss` of that child alone).
#[test]
#[allow(clippy::zombie_processes)]
fn peak_launcher() {
    let Ok(spec) = std::env::var(LAUNCH) else {
        return;
    };
    let spec: serde_json::Value = serde_json::from_str(&spec).expect("launch spec");
    let mut cmd = Command::new(spec["program"].as_str().expect("program"));
    for a in spec["args"].as_array().expect("args") {
        cmd.arg(a.as_str().expect("arg"));
    }
    for e in spec["envs"].as_array().expect("envs") {
        let k = e[0].as_str().expect("env name");
        match e[1].as_str() {
            Some(v) => cmd.env(k, v),
            None => cmd.env_remove(k),
        };
    }
    if let Some(d) = spec["dir"].as_str() {
        cmd.current_dir(d);
    }
    cmd.env_remove(LAUNCH);
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn thalweg");
    let mut err = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        err.read_to_string(&mut s).expect("read stderr");
        s
    });
    let pid = child.id() as libc::pid_t;
    let mut status: libc::c_int = 0;
    // SAFETY: `rusage` is plain data, zero is a valid value; `wait4` writes both out-params
    // for our own child, which nothing else waits for (the `Child` is never waited on).
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut ru) };
    assert_eq!(r, pid, "wait4 failed");
    let stderr = reader.join().expect("stderr reader");
    // Linux reports ru_maxrss in kilobytes.
    let result = serde_json::json!({
        "exited": libc::WIFEXITED(status),
        "code": libc::WEXITSTATUS(status),
        "stderr": stderr,
        "maxrss": ru.ru_maxrss as u64 * 1024,
    });
    println!("PEAK {result}");
}

fn plan_cmd(dem: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = thalweg();
    c.arg("plan").arg(dem).args(["-o"]).arg(out).arg("--quiet");
    c.args(extra);
    c
}

#[test]
fn time_budget_covers_the_whole_call_and_names_the_stage() {
    let dir = tempfile::tempdir().unwrap();
    let hgt = synthetic_hgt(dir.path());
    let out = dir.path().join("r.geojson");
    // 20 m cells: a 5,600 x 5,600 workspace (31 M cells), minutes of work without the budget.
    for budget in ["0.3", "3"] {
        let t0 = Instant::now();
        let (code, stderr, _) = run_with_peak(&mut plan_cmd(
            &hgt,
            &out,
            &[
                "--from",
                "10.3,10.3",
                "--to",
                "10.7,10.7",
                "--cell-size",
                "20",
                "--no-corridor",
                "--max-time",
                budget,
            ],
        ));
        let took = t0.elapsed().as_secs_f64();
        assert_eq!(code, 1, "budget {budget}: {stderr}");
        assert!(
            stderr.contains(&format!("the time budget of {budget} s ran out during ")),
            "{stderr}"
        );
        assert!(
            [
                "reading the DEM",
                "building the workspace",
                "valley detection",
                "planning"
            ]
            .iter()
            .any(|s| stderr.contains(&format!("ran out during {s}"))),
            "the stage is named: {stderr}"
        );
        assert!(stderr.contains("(--max-time)"), "{stderr}");
        let limit: f64 = budget.parse::<f64>().unwrap() + 20.0;
        assert!(
            took < limit,
            "budget {budget} s but the call took {took:.1} s"
        );
        assert!(!out.exists(), "no route file on a timeout");
    }
}

#[test]
fn every_stage_stops_at_an_expired_deadline() {
    let past = Instant::now() - std::time::Duration::from_secs(5);
    let expired = || Timed::new(NoProgress, Deadline::starting_at(past, 1.0).unwrap());
    // Workspace build (nodata, resampling, envelope).
    let step = 0.001;
    let t = GeoTransform::north_up(10.0, 10.4, step, step);
    let dem = Dem {
        elevation: Grid::from_fn(400, 400, |c, r| (c + r) as f32),
        transform: t,
        crs: Some(Crs::wgs84()),
        nodata: None,
        pixel_is: PixelIs::Area,
        format: DemFormat::Memory,
        sample_type: "float32".into(),
        path: "mem.tif".into(),
    };
    let e = Terrain::from_dem(&dem, &TerrainParams::default(), &mut expired()).unwrap_err();
    assert!(matches!(e, TerrainError::Cancelled), "{e}");
    // Valley detection.
    let t = synthetic::generate(&SyntheticParams {
        width: 128,
        height: 128,
        ..SyntheticParams::default()
    })
    .unwrap();
    let e = valley::detect(&t, &ValleyParams::default(), &mut expired()).unwrap_err();
    assert!(matches!(e, ValleyError::Cancelled), "{e}");
    // Planning (cost-to-go, guide, search).
    let v = valley::detect(&t, &ValleyParams::default(), &mut NoProgress).unwrap();
    let (s, g) = thalweg::experiment::demo::pick_start_goal(&t, &v).unwrap();
    let p = Problem::new(&t, &v, s, g);
    let e = thalweg::plan::HybridAStar::default()
        .plan(&p, &mut expired())
        .unwrap_err();
    assert_eq!(e, PlanError::Cancelled);
    // The same with time left plans.
    let mut fresh = Timed::new(NoProgress, Deadline::new(600.0).unwrap());
    assert!(
        thalweg::plan::HybridAStar::default()
            .plan(&p, &mut fresh)
            .is_ok()
    );
}

#[test]
fn memory_budget_refuses_early_with_the_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let hgt = synthetic_hgt(dir.path());
    let out = dir.path().join("r.geojson");
    let t0 = Instant::now();
    let (code, stderr, peak) = run_with_peak(&mut plan_cmd(
        &hgt,
        &out,
        &[
            "--from",
            "10.3,10.3",
            "--to",
            "10.7,10.7",
            "--cell-size",
            "10",
            "--no-corridor",
            "--max-memory",
            "500M",
        ],
    ));
    assert_eq!(code, 2, "{stderr}");
    for part in [
        "--max-memory",
        "estimated peak memory",
        "exceeds the memory budget of 500.0 MiB (524288000 bytes)",
        "workspace of ",
        " cells",
    ] {
        assert!(stderr.contains(part), "'{part}' in: {stderr}");
    }
    // Refused before the 124 M-cell workspace is built: nothing like its memory was used.
    assert!(peak < 200 << 20, "peak {peak} bytes before refusing");
    assert!(t0.elapsed().as_secs_f64() < 30.0);
    assert!(!out.exists());
    for bad in ["abc", "0", "-5G"] {
        let (code, stderr, _) = run_with_peak(&mut plan_cmd(
            &hgt,
            &out,
            &[
                "--from",
                "10.3,10.3",
                "--to",
                "10.7,10.7",
                "--max-memory",
                bad,
            ],
        ));
        assert_eq!(code, 2, "{bad}: {stderr}");
        assert!(stderr.contains("--max-memory"), "{stderr}");
    }
}

/// The scenario pairs: DEM, optional --bbox, from, to.
const PAIRS: [(&str, Option<&str>, &str, &str); 7] = [
    (
        "sangabriel_bigtujunga_srtm30m_utm11.tif",
        Some("34.255,-118.295,34.335,-118.085"),
        "34.30642,-118.16110",
        "34.30745,-118.10863",
    ),
    (
        "sangabriel_bigtujunga_srtm30m_utm11.tif",
        Some("34.255,-118.295,34.335,-118.085"),
        "34.30047,-118.27088",
        "34.28069,-118.22039",
    ),
    (
        "karakoram_baltoro_srtm3.tif",
        None,
        "35.65750,76.09333",
        "35.73833,76.51917",
    ),
    (
        "karakoram_baltoro_srtm3.tif",
        None,
        "35.67417,76.12667",
        "35.84583,76.51083",
    ),
    (
        "karakoram_baltoro_srtm3.tif",
        None,
        "35.71250,76.20833",
        "35.86917,76.74917",
    ),
    (
        "S05W070.hgt",
        None,
        "-4.86500,-69.75417",
        "-4.30917,-69.28833",
    ),
    (
        "S05W070.hgt",
        None,
        "-4.94667,-69.84167",
        "-4.59333,-69.17833",
    ),
];

/// The largest estimate the CLI noted (`memory: estimated peak at most ... (N bytes`).
fn noted_estimate(stderr: &str) -> Option<u64> {
    stderr
        .lines()
        .filter_map(|l| {
            let rest = l.split("memory: estimated peak at most ").nth(1)?;
            let n = rest.split('(').nth(1)?.split(' ').next()?;
            n.parse::<u64>().ok()
        })
        .max()
}

#[test]
fn memory_estimate_bounds_the_peak_on_the_scenario_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.geojson");
    let mut checked = 0;
    for (name, bbox, from, to) in PAIRS {
        let Some(path) = dem(name) else { return };
        let mut extra = vec!["--from", from, "--to", to];
        if let Some(b) = bbox {
            extra.extend(["--bbox", b]);
        }
        let (code, stderr, peak) = run_with_peak(&mut plan_cmd(&path, &out, &extra));
        assert!(code == 0 || code == 1, "{name} {from} -> {to}: {stderr}");
        let est = noted_estimate(&stderr)
            .unwrap_or_else(|| panic!("no memory note for {name} {from} -> {to}: {stderr}"));
        eprintln!(
            "{name} {from} -> {to}: peak {:.1} MiB, estimate {:.1} MiB",
            peak as f64 / (1 << 20) as f64,
            est as f64 / (1 << 20) as f64
        );
        assert!(
            est >= peak,
            "{name} {from} -> {to}: estimate {est} bytes below the measured peak {peak} bytes"
        );
        checked += 1;
    }
    assert_eq!(checked, PAIRS.len());
}

#[test]
fn timings_name_every_stage_and_add_up() {
    let dir = tempfile::tempdir().unwrap();
    let hgt = synthetic_hgt(dir.path());
    let out = dir.path().join("r.geojson");
    let o = plan_cmd(
        &hgt,
        &out,
        &[
            "--from",
            "10.40,10.40",
            "--to",
            "10.45,10.47",
            "--no-cache",
            "--timings",
        ],
    )
    .output()
    .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let line = stderr
        .lines()
        .find_map(|l| l.strip_prefix("note: timings: "))
        .unwrap_or_else(|| panic!("no timings line: {stderr}"));
    for stage in [
        "cost-to-go",
        "hybrid A* search",
        "route optimiser",
        "checking the route",
        "mission reduction",
        "writing the route",
    ] {
        assert!(line.contains(stage), "{stage} missing: {line}");
    }
    // "<label> <ms> ms" parts, then "total <ms> ms": the parts (those shown, ≥ 0.5 ms) add up
    // to at most the total, and to within a few ms of it.
    let (parts, total) = line.rsplit_once("; total ").unwrap();
    let ms = |s: &str| -> f64 {
        s.trim()
            .strip_suffix(" ms")
            .and_then(|v| v.rsplit(' ').next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("not a time: {s}"))
    };
    let total = ms(&format!("x {total}"));
    let sum: f64 = parts.split(", ").map(ms).sum();
    let shown = parts.split(", ").count() as f64;
    assert!(sum <= total + 0.05 * shown, "{sum} > {total}: {line}");
    assert!(total - sum < 0.5 * 20.0 + 1.0, "{sum} vs {total}: {line}");
}
