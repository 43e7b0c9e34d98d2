"""Measures the Python package: overhead per plan against the native call, and batch
throughput on a Dask LocalCluster with 1 and 2 worker processes.

    python python/bench/bench.py [--pairs 50] [--repeat 11]

Prints medians (the machine is noisy: run it on a quiet machine and read the medians).
"""

import argparse
import os
import pathlib
import statistics
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

import thalweg  # noqa: E402
import thalweg.batch as batch  # noqa: E402
from test_batch import random_pairs  # noqa: E402

DATA = pathlib.Path(os.environ.get("THALWEG_DATA", HERE.parents[2] / "shared" / "dem"))
TILE = DATA / "sangabriel_bigtujunga_srtm30m_utm11.tif"
BBOX = (34.255, -118.295, 34.335, -118.085)
PAIRS = [((34.30642, -118.16110), (34.30745, -118.10863)),
         ((34.30047, -118.27088), (34.28069, -118.22039))]
OPTIONS = dict(max_time=600.0, max_expansions=150_000)


def overhead(repeat):
    ws = thalweg.open(TILE, bbox=BBOX)
    for start, goal in PAIRS:
        ws.plan(start, goal)  # warm the valley map
        ratios, py, rs = [], [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            r = ws.plan(start, goal)
            t = time.perf_counter() - t0
            py.append(t)
            rs.append(r.call_time_s)
            ratios.append((t - r.call_time_s) / r.call_time_s)
        print(f"overhead {start}->{goal}: python {statistics.median(py) * 1e3:.2f} ms, "
              f"native {statistics.median(rs) * 1e3:.2f} ms, overhead median "
              f"{statistics.median(ratios) * 100:.2f} % (of the native call)")


def throughput(n_pairs):
    from dask.distributed import Client, LocalCluster

    ws_syn = thalweg.synthetic(128, 128)
    ws_sg = thalweg.open(TILE, bbox=BBOX)
    cases = [
        ("synthetic", "synthetic", random_pairs(ws_syn, n_pairs, 11),
         dict(synthetic={"width": 128, "height": 128})),
        ("san-gabriel", str(TILE), random_pairs(ws_sg, n_pairs, 5, min_km=3.0),
         dict(bbox=BBOX)),
    ]
    for name, sources, pairs, ws_opts in cases:
        t0 = time.perf_counter()
        serial = batch.plan_many(pairs, sources, as_frame=False, **ws_opts, **OPTIONS)
        t_serial = time.perf_counter() - t0
        print(f"{name}: serial {len(pairs) / t_serial:.2f} routes/s "
              f"({sum(r.ok for r in serial)}/{len(pairs)} found)")
        rates = {}
        for workers in (1, 2):
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=None, silence_logs=40) as cluster, \
                    Client(cluster) as client:
                client.run(lambda: None)
                t0 = time.perf_counter()
                batch.plan_many(pairs, sources, client=client, as_frame=False, **ws_opts,
                                **OPTIONS)
                dt = time.perf_counter() - t0
                import psutil  # comes with distributed

                rss = client.run(lambda: psutil.Process().memory_info().rss)
                rates[workers] = len(pairs) / dt
                print(f"{name}: {workers} worker(s) {rates[workers]:.2f} routes/s, "
                      f"RSS per worker {statistics.median(rss.values()) / 2**20:.0f} MiB")
        print(f"{name}: speed-up 2 vs 1 workers {rates[2] / rates[1]:.2f}x")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", type=int, default=50)
    ap.add_argument("--repeat", type=int, default=11)
    a = ap.parse_args()
    overhead(a.repeat)
    throughput(a.pairs)


if __name__ == "__main__":
    main()
