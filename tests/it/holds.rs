//! Missions with per-leg airspeeds and holds on a real tile (Big Tujunga Canyon, SRTM 30 m):
//! the `.waypoints` carries `MAV_CMD_NAV_LOITER_TIME` and `MAV_CMD_DO_CHANGE_SPEED` items (read
//! back by the crate and by pymavlink's `mavwp`), the times are monotone and add up, and a hold
//! whose loiter circle would hit the canyon wall is not flyable.

use std::path::Path;

use thalweg::export::waypoints;

const TILE: &str = "sangabriel_bigtujunga_srtm30m_utm11.tif";
/// A point of the canyon floor between the ends of the upper-canyon pair.
const VIA: (f64, f64) = (34.3093575, -118.1484190);

/// A mission: start at 22 m/s, the via-point (at `alt`, if any) holding 60 s and then 28 m/s.
fn mission(dir: &Path, alt: Option<f64>, extra: &str) -> std::path::PathBuf {
    let p = dir.join("m.toml");
    let alt = alt.map(|a| format!("alt_m = {a}\n")).unwrap_or_default();
    std::fs::write(
        &p,
        format!(
            "[start]\nlat = 34.30642\nlon = -118.16110\nairspeed_mps = 22.0\n\n\
             [[waypoint]]\nlat = {}\nlon = {}\n{alt}airspeed_mps = 28.0\nhold_s = 60.0\n{extra}\n\
             [goal]\nlat = 34.30745\nlon = -118.10863\n",
            VIA.0, VIA.1
        ),
    )
    .unwrap();
    p
}

fn plan(dem: &Path, mission: &Path, outs: &[&Path], extra: &[&str]) -> std::process::Output {
    let mut c = crate::it::common::thalweg();
    c.arg("plan")
        .arg(dem)
        .arg("--mission")
        .arg(mission)
        .args(extra);
    for o in outs {
        c.arg("-o").arg(o);
    }
    c.output().unwrap()
}

/// `(time_s, lat, lon)` of the CSV's samples.
fn csv_times(path: &Path) -> Vec<(f64, f64, f64)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("distance_m"))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[9].parse().unwrap(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
            )
        })
        .collect()
}

/// Seconds of the `flight time H:MM:SS` / `M:SS` after `key` in `text`.
fn flight_time_after(text: &str, key: &str) -> f64 {
    let line = text.lines().find(|l| l.contains(key)).unwrap();
    let t = line.split("flight time ").nth(1).unwrap();
    let t = t.split(',').next().unwrap();
    t.split(':')
        .map(|v| v.trim().parse::<f64>().unwrap())
        .fold(0.0, |acc, v| acc * 60.0 + v)
}

/// `seq frame command p1 p2 p3 p4 x y z` per item as pymavlink reads the file; `None` when
/// pymavlink is missing outside CI.
fn mavwp_items(path: &Path) -> Option<Vec<Vec<f64>>> {
    let script = "import sys\nfrom pymavlink import mavwp\nl = mavwp.MAVWPLoader()\nn = l.load(sys.argv[1])\nfor i in range(n):\n    w = l.wp(i)\n    print(w.seq, w.frame, w.command, w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z)\n";
    let ci = std::env::var("CI").is_ok_and(|v| v == "true");
    let o = match std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(path)
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            assert!(
                !ci,
                "python3 is needed for the pymavlink oracle under CI: {e}"
            );
            eprintln!("skipping the pymavlink oracle: {e}");
            return None;
        }
    };
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        if err.contains("No module named") && !ci {
            eprintln!("skipping the pymavlink oracle: {err}");
            return None;
        }
        panic!("pymavlink could not read the mission: {err}");
    }
    Some(
        String::from_utf8(o.stdout)
            .unwrap()
            .lines()
            .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
            .collect(),
    )
}

/// Two legs at 22 and 28 m/s and a 60 s hold at the via-point, raised to 1000 m MSL (where the
/// loiter circle clears the canyon walls): flyable, with the loiter and speed items in the
/// `.waypoints` (pymavlink reads them), monotone times, and the total the sum of the legs.
#[test]
fn two_airspeeds_and_a_hold_on_a_real_canyon() {
    let Some(dem) = crate::it::common::dem(TILE) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let m = mission(dir.path(), Some(1000.0), "");
    let (wp, csv, plan_file) = (
        dir.path().join("m.waypoints"),
        dir.path().join("m.csv"),
        dir.path().join("m.plan"),
    );
    let o = plan(&dem, &m, &[&wp, &csv, &plan_file], &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("hold at waypoint 1: loiter circle and exit checked"),
        "{err}"
    );
    assert!(err.contains("flyable: true"), "{err}");
    assert!(err.contains("mission:"), "the mission is reduced: {err}");
    let items = waypoints::parse(&std::fs::read_to_string(&wp).unwrap()).unwrap();
    let loiter: Vec<_> = items.iter().filter(|i| i.command == 19).collect();
    assert_eq!(loiter.len(), 1, "{items:?}");
    let l = loiter[0];
    assert_eq!(l.params[0], 60.0);
    assert_eq!((l.params[1], l.params[3]), (1.0, 1.0));
    // The default radius: the turning radius at the arriving leg's 22 m/s.
    let at22 = thalweg::plan::Aircraft {
        airspeed_mps: 22.0,
        ..Default::default()
    };
    assert!((l.params[2] - at22.turn_radius_m()).abs() < 1e-3, "{l:?}");
    assert!((l.lat_deg - VIA.0).abs() < 1e-7 && (l.lon_deg - VIA.1).abs() < 1e-7);
    assert!((l.alt_m - 1000.0).abs() < 0.01);
    let speeds: Vec<(u32, f64)> = items
        .iter()
        .filter(|i| i.command == 178)
        .map(|i| (i.seq, i.params[1]))
        .collect();
    assert_eq!(speeds.len(), 2, "{items:?}");
    assert_eq!(speeds[0].1, 22.0);
    assert_eq!(
        speeds[1],
        (l.seq + 1, 28.0),
        "the new speed right after the loiter"
    );
    if let Some(py) = mavwp_items(&wp) {
        assert_eq!(py.len(), items.len());
        for (a, b) in py.iter().zip(&items) {
            assert_eq!(a[2] as u32, b.command);
            assert_eq!(a[0] as u32, b.seq);
            for k in 0..4 {
                assert!((a[3 + k] - b.params[k]).abs() < 1e-5, "{a:?} vs {b:?}");
            }
        }
        let py_loiter = py.iter().find(|w| w[2] == 19.0).unwrap();
        assert!((py_loiter[7] - VIA.0).abs() < 1e-6 && py_loiter[9] == 1000.0);
    }
    // .plan: the same items, the cruise speed the aircraft's.
    let p: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan_file).unwrap()).unwrap();
    let cmds: Vec<u64> = p["mission"]["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["command"].as_u64().unwrap())
        .collect();
    assert_eq!(cmds.iter().filter(|&&c| c == 19).count(), 1);
    assert_eq!(cmds.iter().filter(|&&c| c == 178).count(), 2);
    assert_eq!(
        p["mission"]["cruiseSpeed"].as_f64().unwrap(),
        thalweg::plan::Aircraft::default().airspeed_mps
    );
    // Times: monotone, the hold's time after the via-point, the total the legs' sum.
    let t = csv_times(&csv);
    assert!(t.windows(2).all(|w| w[1].0 >= w[0].0), "times decrease");
    let k = t
        .iter()
        .position(|q| (q.1 - VIA.0).hypot(q.2 - VIA.1) < 2e-6)
        .expect("the via-point is a sample");
    let r = at22.turn_radius_m();
    let hold = 60.0 + (r + std::f64::consts::TAU * r) / 22.0;
    let gap = t[k + 1].0 - t[k].0;
    assert!(
        gap > hold && gap < hold + 5.0,
        "gap {gap} s after the hold ({hold} s)"
    );
    let total = t.last().unwrap().0;
    let (l1, l2) = (
        flight_time_after(&err, "leg 1/2"),
        flight_time_after(&err, "leg 2/2"),
    );
    let whole = flight_time_after(&err, "hybrid-astar:");
    assert!((whole - total).abs() <= 0.5, "{whole} vs {total}");
    assert!((l1 + l2 - total).abs() <= 1.0, "{l1} + {l2} vs {total}");
    assert!(l1 > hold, "the hold counts in the first leg: {l1}");
}

/// The same hold at the route's own altitude (50 m over the canyon floor): the loiter circle
/// runs into the valley walls. The route itself is flyable (each leg says so), but the run is
/// not: the hold is named with its clearance and the altitude it needs, and the `.plan` is
/// refused (exit 1) unless `--allow-unflyable`. Bad hold values are bad input naming the stop.
#[test]
fn a_hold_against_the_canyon_wall_is_not_flyable() {
    let Some(dem) = crate::it::common::dem(TILE) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let m = mission(dir.path(), None, "");
    let (wp, plan_file) = (dir.path().join("w.waypoints"), dir.path().join("w.plan"));
    let o = plan(&dem, &m, &[&wp, &plan_file], &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("leg 1/2") && err.contains("flyable: true"),
        "the legs alone are flyable: {err}"
    );
    assert!(
        err.contains("not flyable: hold at waypoint 1")
            && err.contains("clears the terrain by only")
            && err.contains("it needs an altitude of at least"),
        "{err}"
    );
    assert!(err.contains("a hold cannot be flown"), "{err}");
    assert!(!plan_file.exists());
    let o = plan(&dem, &m, &[&wp, &plan_file], &["--allow-unflyable"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let p = std::fs::read_to_string(&plan_file).unwrap();
    assert!(p.contains("NOT flyable: a hold cannot be flown"), "{p}");
    // Bad input: exit 2 naming the stop.
    for (extra, what) in [
        (
            "hold_radius_m = 20.0\n",
            "waypoint 1: hold_radius_m 20 is tighter",
        ),
        (
            "hold_radius_m = -5.0\n",
            "waypoint 1: hold_radius_m -5 is out of range",
        ),
    ] {
        let m = mission(dir.path(), None, extra);
        let o = plan(&dem, &m, &[&wp], &[]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(what), "{err}");
    }
}
