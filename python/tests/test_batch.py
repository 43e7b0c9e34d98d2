"""Batch planning: Dask LocalCluster with two worker processes against the serial fallback."""

import json
import random
import re

import numpy as np
import pytest

import thalweg
import thalweg.batch as batch
from conftest import need_tile


def random_pairs(ws, n, seed, min_km=2.0, max_km=6.0):
    """`n` seeded pairs of valley cells (where sites for valley flight are), `min_km` to
    `max_km` apart."""
    rng = random.Random(seed)
    mask = ws.valleys().mask
    rows, cols = np.nonzero(mask[::-1])  # row 0 of the flipped mask is the south edge
    cs = ws.cell_size
    out = []
    while len(out) < n:
        i, j = rng.randrange(len(rows)), rng.randrange(len(rows))
        a = ((cols[i] + 0.5) * cs, (rows[i] + 0.5) * cs)
        b = ((cols[j] + 0.5) * cs, (rows[j] + 0.5) * cs)
        d = np.hypot(a[0] - b[0], a[1] - b[1])
        if not (min_km * 1000 <= d <= max_km * 1000):
            continue
        out.append((ws.to_latlon(*a), ws.to_latlon(*b)))
    return out


def untimed(v):
    """A JSON value without its wall-time fields (they differ between any two runs)."""
    if isinstance(v, dict):
        return {k: untimed(x) for k, x in v.items() if not k.endswith("time_s")}
    if isinstance(v, list):
        return [untimed(x) for x in v]
    return v


def same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.index == y.index and x.ok == y.ok and x.kind == y.kind
        if x.ok:
            assert x.route.metrics["length_m"] == y.route.metrics["length_m"]
            assert np.array_equal(x.route.samples, y.route.samples)
            assert untimed(json.loads(x.route.export("geojson"))) == untimed(
                json.loads(y.route.export("geojson")))
            assert untimed(x.route.metrics) == untimed(y.route.metrics)
        else:
            # Messages carry the elapsed time; everything else must agree.
            secs = re.compile(r"[0-9.]+ s\b")
            assert secs.sub("T s", x.error) == secs.sub("T s", y.error)


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("dask.distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


SYN = {"width": 128, "height": 128}
# Only the expansion budget binds (a time budget could stop one run and not the other).
OPTIONS = dict(max_time=600.0, max_expansions=150_000)


def test_serial_fallback_reports_failures_per_pair(demo_ws, demo_pair):
    pairs = [demo_pair, ((0.0, 0.0), demo_pair[1]), demo_pair]
    res = batch.plan_many(pairs, "synthetic", as_frame=False, synthetic=SYN, **OPTIONS)
    assert [r.index for r in res] == [0, 1, 2]
    assert res[0].ok and res[2].ok and not res[1].ok
    assert res[1].kind == "bad_input" and "off the map" in res[1].error


def test_dask_equals_serial_on_demo_terrain(client, demo_ws):
    pairs = random_pairs(demo_ws, 50, seed=11)
    serial = batch.plan_many(pairs, "synthetic", as_frame=False, synthetic=SYN,
                             **OPTIONS)
    batch.clear_cache()
    dask = batch.plan_many(pairs, "synthetic", client=client, as_frame=False,
                           synthetic=SYN, **OPTIONS)
    same(serial, dask)
    assert sum(r.ok for r in dask) >= 40


def test_dask_equals_serial_on_a_real_tile(client):
    tile = need_tile("sangabriel_bigtujunga_srtm30m_utm11.tif")
    bbox = (34.255, -118.295, 34.335, -118.085)
    ws = thalweg.open(tile, bbox=bbox)
    pairs = random_pairs(ws, 50, seed=5, min_km=3.0)
    serial = batch.plan_many(pairs, str(tile), as_frame=False, bbox=bbox, **OPTIONS)
    dask = batch.plan_many(pairs, str(tile), client=client, as_frame=False, bbox=bbox, **OPTIONS)
    same(serial, dask)
    assert sum(r.ok for r in dask) >= 40


def test_frame_output(demo_ws, demo_pair):
    pd = pytest.importorskip("pandas")
    frame = batch.plan_many([demo_pair, demo_pair], "synthetic", as_frame=True,
                            synthetic=SYN, **OPTIONS)
    assert isinstance(frame, pd.DataFrame)
    assert list(frame["index"]) == [0, 1]
    assert frame["flyable"].all()
    assert (frame["length_m"] > 0).all()
