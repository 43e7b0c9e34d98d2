"""The Python package against the library and the CLI."""

import json
import pickle
import subprocess
import threading
import time
import tomllib

import numpy as np
import pytest

import thalweg
from conftest import REPO, cli_binary, need_tile


def test_demo_route_is_flyable_and_complete(demo_ws, demo_pair):
    start, goal = demo_pair
    r = demo_ws.plan(start=start, goal=goal)
    assert r.planner == "hybrid-astar"
    assert r.flyable
    s = r.samples
    assert s.dtype == thalweg.SAMPLE_DTYPE
    assert len(s) > 10
    # The dense samples start and end at the endpoints and keep the margin.
    assert s["lat"][0] == pytest.approx(start[0], abs=1e-4)
    assert s["lon"][-1] == pytest.approx(goal[1], abs=1e-4)
    assert np.all(np.diff(s["s_m"]) >= 0)
    assert s["agl_m"].min() >= 50.0 - 1.0
    m = r.metrics
    assert m["length_m"] > 0 and m["flyability"]["flyable"] is True
    assert r.stats["expanded"] > 0
    assert len(r.waypoints) >= 2


def test_planners_and_options(demo_ws, demo_pair):
    start, goal = demo_pair
    d = demo_ws.plan(start, goal, planner="dijkstra-valley")
    assert d.planner == "dijkstra-valley"
    slow = demo_ws.plan(start, goal, aircraft={"airspeed_mps": 25.0, "max_bank_deg": 30.0,
                                               "min_turn_radius_m": 200.0})
    assert slow.metrics["flyability"]["min_turn_radius_m"] >= 200.0 - 1.0


def test_via_points_are_visited_in_order(demo_ws, demo_pair):
    start, goal = demo_pair
    direct = demo_ws.plan(start, goal).samples
    # A point of the direct route (so a valley point) as the via-point.
    k = len(direct) // 2
    v = (float(direct["lat"][k]), float(direct["lon"][k]))
    r = demo_ws.plan(start, goal, via=[v])
    s = r.samples
    d = (s["lat"] - v[0]) ** 2 + (s["lon"] - v[1]) ** 2
    assert d.min() < 1e-9
    assert s["lat"][-1] == pytest.approx(goal[0], abs=1e-4)
    with pytest.raises(ValueError, match=r"via\[0\]"):
        demo_ws.plan(start, goal, via=[(0.0, 0.0)])


def test_no_fly_zones_are_avoided(demo_ws, demo_pair):
    start, goal = demo_pair
    direct = demo_ws.plan(start, goal).samples
    k = len(direct) // 2
    lat, lon = float(direct["lat"][k]), float(direct["lon"][k])
    d = 0.002
    square = {"type": "Polygon", "coordinates": [[
        [lon - d, lat - d], [lon + d, lat - d], [lon + d, lat + d], [lon - d, lat + d],
        [lon - d, lat - d]]]}

    class Shape:  # a shapely-like object
        __geo_interface__ = square

    for zones in (square, Shape(), [{"type": "Feature", "properties": {"name": "sq"},
                                     "geometry": square}]):
        r = demo_ws.plan(start, goal, no_fly=zones)
        s = r.samples
        inside = ((np.abs(s["lat"] - lat) < d * 0.99) & (np.abs(s["lon"] - lon) < d * 0.99))
        assert not inside.any()
        assert r.flyable
    with pytest.raises(ValueError, match="inside the no-fly zone 'sq'"):
        demo_ws.plan((lat, lon), goal, no_fly={"type": "Feature", "properties": {"name": "sq"},
                                                "geometry": square})
    with pytest.raises(ValueError, match="no_fly"):
        demo_ws.plan(start, goal, no_fly=[42])


def test_threats_cost_exposure_and_can_be_avoided(demo_ws, demo_pair):
    start, goal = demo_pair
    direct = demo_ws.plan(start, goal).samples
    k = len(direct) // 2
    lat, lon = float(direct["lat"][k]), float(direct["lon"][k])
    threat = (lat + 0.012, lon, 10.0, 8.0)
    # w_exposure = 0: the threat-blind route, with its exposure measured.
    blind = demo_ws.plan(start, goal, threats=[threat], w_exposure=0.0)
    seen = blind.metrics["exposure"]["total"]["exposed_length_m"]
    assert seen > 0, "the threat should see the threat-blind route"
    assert (blind.samples["seen_by"] > 0).any()
    masked = demo_ws.plan(start, goal, threats=[threat], w_exposure=20.0)
    assert masked.flyable
    assert masked.metrics["exposure"]["total"]["exposed_length_m"] < seen
    # The same threat as a dict and as GeoJSON gives the same route.
    as_dict = demo_ws.plan(start, goal, w_exposure=20.0, threats=[
        {"lat": threat[0], "lon": threat[1], "height_agl_m": 10.0, "range_km": 8.0}])
    as_geojson = demo_ws.plan(start, goal, w_exposure=20.0, threats={
        "type": "FeatureCollection", "features": [{
            "type": "Feature", "properties": {"height_agl_m": 10.0, "range_km": 8.0},
            "geometry": {"type": "Point", "coordinates": [threat[1], threat[0]]}}]})
    for r in (as_dict, as_geojson):
        assert np.array_equal(r.samples["x_m"], masked.samples["x_m"])
    try:
        hidden = demo_ws.plan(start, goal, threats=[threat], avoid_detection=True)
    except thalweg.NoRoute:
        pass
    else:
        assert hidden.flyable
        assert not (hidden.samples["seen_by"] > 0).any()
        assert hidden.metrics["exposure"]["total"]["exposed_length_m"] == 0
    # No threats: no exposure metrics, seen_by all zero.
    plain = demo_ws.plan(start, goal)
    assert "exposure" not in plain.metrics
    assert not plain.samples["seen_by"].any()
    with pytest.raises(ValueError, match="threats"):
        demo_ws.plan(start, goal, threats=[(95.0, lon)])
    with pytest.raises(ValueError, match="avoid_detection needs threats"):
        demo_ws.plan(start, goal, avoid_detection=True)
    with pytest.raises(ValueError, match="w_exposure"):
        demo_ws.plan(start, goal, threats=[threat], w_exposure=-1.0)
    with pytest.raises(ValueError, match="threats\\[0\\]"):
        demo_ws.plan(start, goal, threats=[{"lon": lon}])


def test_bad_input_is_value_error(demo_ws, demo_pair):
    start, goal = demo_pair
    with pytest.raises(ValueError, match="off the map"):
        demo_ws.plan(start=(0.0, 0.0), goal=goal)
    with pytest.raises(ValueError, match="latitude"):
        demo_ws.plan(start=(95.0, 0.0), goal=goal)
    with pytest.raises(ValueError):
        demo_ws.plan(start, goal, planner="no-such-planner")
    with pytest.raises(ValueError, match="aircraft"):
        demo_ws.plan(start, goal, aircraft={"max_climb_deg": -5})
    with pytest.raises(ValueError, match="unknown parameter"):
        demo_ws.plan(start, goal, aircraft={"wingspan": 3})
    with pytest.raises(ValueError, match="max_time"):
        demo_ws.plan(start, goal, max_time=float("nan"))
    with pytest.raises(ValueError):
        demo_ws.plan(start=(1, 2, 3, 4), goal=goal)
    with pytest.raises(ValueError, match="objective"):
        demo_ws.plan(start, goal, objective="fastest")
    with pytest.raises(ValueError):
        thalweg.open("/nonexistent/dem.tif")
    with pytest.raises(ValueError):
        demo_ws.valleys(method="curvature", sigma_m=-1)


def test_no_route_is_an_exception_with_the_reason(demo_ws, demo_pair):
    start, goal = demo_pair
    with pytest.raises(thalweg.NoRoute, match="budget"):
        demo_ws.plan(start, goal, max_expansions=1)
    assert issubclass(thalweg.NoRoute, Exception)


def test_valleys_arrays(demo_ws):
    v = demo_ws.valleys()
    assert v.mask.shape == demo_ws.shape and v.mask.dtype == bool
    assert v.distance.shape == demo_ws.shape and v.distance.dtype == np.float32
    assert v.count == int(v.mask.sum()) > 0
    assert np.all(v.distance[v.mask] == 0)
    assert v.transform == demo_ws.transform
    f = demo_ws.valleys(method="flow")
    assert f.method == "flow" and f.count > 0


def test_exports_and_geo_interface(demo_ws, demo_pair, tmp_path):
    shapely = pytest.importorskip("shapely.geometry")
    r = demo_ws.plan(*demo_pair)
    line = shapely.shape(r)
    assert line.geom_type == "LineString" and line.has_z
    assert len(line.coords) == len(r.samples)
    gj = json.loads(r.to_geojson())
    assert gj["type"] == "FeatureCollection"
    for ext in thalweg.ROUTE_FORMATS:
        p = tmp_path / f"route.{ext}"
        r.write(p)
        assert p.read_text() == r.export(ext)
    with pytest.raises(ValueError):
        r.write(tmp_path / "route.shp")
    assert not (tmp_path / "route.shp").exists()


def test_pandas(demo_ws, demo_pair):
    pytest.importorskip("pandas")
    df = demo_ws.plan(*demo_pair).to_pandas()
    assert list(df.columns) == list(thalweg.SAMPLE_DTYPE.names)
    assert df["agl_m"].min() > 0


def test_pickle_round_trip(demo_ws, demo_pair, tmp_path):
    r = demo_ws.plan(*demo_pair)
    back = pickle.loads(pickle.dumps(r))
    assert back.flyable == r.flyable and back.metrics == r.metrics
    assert np.array_equal(back.samples, r.samples)
    back.write(tmp_path / "r.kml")
    assert (tmp_path / "r.kml").read_text() == r.export("kml")
    with pytest.raises(TypeError):
        pickle.dumps(demo_ws)


def test_gil_is_released_while_planning(demo_ws, demo_pair):
    stamps = []
    stop = threading.Event()

    def tick():
        while not stop.is_set():
            stamps.append(time.perf_counter())
            time.sleep(0.0005)

    t = threading.Thread(target=tick)
    t.start()
    time.sleep(0.01)
    # A slower search (paper objective, exact epsilon) so the call lasts long enough to see.
    t0 = time.perf_counter()
    demo_ws.plan(*demo_pair, planner="trrt", seed=3)
    demo_ws.plan(*demo_pair, epsilon=1.0)
    t1 = time.perf_counter()
    stop.set()
    t.join()
    inside = [s for s in stamps if t0 < s < t1]
    # With the GIL held for the whole call the ticker could not run in between.
    assert len(inside) >= 3, (len(inside), t1 - t0)


def test_from_array_equals_open_on_a_real_tile():
    """A DEM handed over as (array, transform, CRS) — what rasterio gives — builds the same
    workspace and the same route as the file itself."""
    path = need_tile("sangabriel_bigtujunga_srtm30m_utm11.tif")
    bbox = (34.255, -118.295, 34.335, -118.085)
    ws_file = thalweg.open(path, bbox=bbox)
    try:
        import rasterio
    except ImportError:
        rasterio = None
    if rasterio is not None:
        with rasterio.open(path) as ds:
            arr, transform, crs, nodata = ds.read(1), ds.transform, ds.crs, ds.nodata
    else:
        # Without rasterio: the same triple read by the library's own reader, through a
        # full-resolution copy of the source grid (not the resampled workspace).
        ws_native = thalweg.open(path)
        arr = ws_native.elevation
        transform, crs, nodata = ws_native.transform, ws_native.crs, None
    ws_arr = thalweg.Workspace.from_array(arr, transform, crs, nodata, bbox=bbox)
    assert ws_arr.shape == ws_file.shape
    assert np.allclose(ws_arr.elevation, ws_file.elevation, equal_nan=True, atol=1e-3)
    start, goal = (34.30642, -118.16110), (34.30745, -118.10863)
    a = ws_file.plan(start, goal)
    b = ws_arr.plan(start, goal)
    assert np.allclose(a.samples["alt_msl_m"], b.samples["alt_msl_m"], atol=1e-6)


def _scenario(name):
    with open(REPO / "scenarios" / f"{name}.toml", "rb") as f:
        return tomllib.load(f)


@pytest.mark.parametrize("scenario", ["ws1-sangabriel", "ws2-baltoro"])
def test_python_equals_cli_on_the_scenario_pairs(scenario, tmp_path):
    sc = _scenario(scenario)
    tile = need_tile(sc["workspace"]["dem"])
    crop = sc["workspace"].get("crop")
    bbox = None if crop is None else (crop["south"], crop["west"], crop["north"], crop["east"])
    ws = thalweg.open(tile, bbox=bbox)
    binary = cli_binary()
    for pair in sc["pairs"]:
        start = (pair["start"]["lat"], pair["start"]["lon"])
        goal = (pair["goal"]["lat"], pair["goal"]["lon"])
        out = tmp_path / f"{pair['name']}.geojson"
        cmd = [str(binary), "plan", str(tile), "--from", f"{start[0]},{start[1]}",
               "--to", f"{goal[0]},{goal[1]}", "-o", str(out)]
        if bbox is not None:
            cmd += ["--bbox", ",".join(str(v) for v in bbox)]
        subprocess.run(cmd, check=True, capture_output=True, timeout=600)
        cli = json.loads(out.read_text())
        py = json.loads(ws.plan(start, goal).to_geojson())
        line = lambda fc: next(f for f in fc["features"]
                               if f["geometry"]["type"] == "LineString")["geometry"]["coordinates"]
        assert line(py) == line(cli), pair["name"]
