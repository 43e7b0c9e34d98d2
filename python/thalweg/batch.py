"""Batch planning: many start/goal pairs over one region, one task per pair, on Dask.

::

    from dask.distributed import Client, LocalCluster
    import thalweg.batch

    client = Client(LocalCluster(n_workers=2, threads_per_worker=1))
    results = thalweg.batch.plan_many(pairs, "S33W070.hgt", client=client)

Each worker process opens the region's workspace once and keeps it (a small per-process cache
keyed by the sources and workspace options), so a region is preprocessed once per worker, not
once per pair. Results come back in input order and equal a serial run (the planners are
deterministic for a given seed). A pair that fails does not stop the batch: its row carries the
error. Progress is Dask's own: the dashboard, or ``dask.distributed.progress`` on the futures
returned by :func:`submit_many`.

Without a client the same function runs the pairs serially in this process.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any, Dict, Hashable, List, Optional, Sequence, Tuple, Union

import thalweg

__all__ = ["plan_many", "submit_many", "PairResult", "clear_cache"]

Pair = Tuple[Sequence[float], Sequence[float]]

#: Options that shape the workspace (cached per worker); the rest go to ``Workspace.plan``.
WORKSPACE_OPTIONS = ("crs", "bbox", "cell_size", "max_fill_cells", "synthetic")

_CACHE: "OrderedDict[Hashable, thalweg.Workspace]" = OrderedDict()
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 4


class PairResult:
    """One pair's outcome: ``route`` (a :class:`thalweg.Route`) or ``error`` with its ``kind``
    (``"no_route"`` or ``"bad_input"``)."""

    __slots__ = ("index", "start", "goal", "route", "error", "kind")

    def __init__(self, index: int, start: Sequence[float], goal: Sequence[float],
                 route: Optional["thalweg.Route"] = None, error: Optional[str] = None,
                 kind: Optional[str] = None) -> None:
        self.index = index
        self.start = tuple(start)
        self.goal = tuple(goal)
        self.route = route
        self.error = error
        self.kind = kind

    @property
    def ok(self) -> bool:
        """True when a route was found."""
        return self.route is not None

    def __getstate__(self) -> Dict[str, Any]:
        return {k: getattr(self, k) for k in self.__slots__}

    def __setstate__(self, state: Dict[str, Any]) -> None:
        for k in self.__slots__:
            setattr(self, k, state[k])

    def __repr__(self) -> str:
        what = repr(self.route) if self.ok else f"{self.kind}: {self.error}"
        return f"PairResult({self.index}, {what})"


def _freeze(v: Any) -> Hashable:
    if isinstance(v, dict):
        return tuple(sorted((k, _freeze(x)) for k, x in v.items()))
    if isinstance(v, (list, tuple)):
        return tuple(_freeze(x) for x in v)
    return v


def _sources_key(sources: Any) -> Hashable:
    if isinstance(sources, (list, tuple)):
        return tuple(str(s) for s in sources)
    return (str(sources),)


def _workspace(sources: Any, ws_options: Dict[str, Any]) -> "thalweg.Workspace":
    """This process's workspace for ``sources`` + options, built once and kept (LRU of 4)."""
    key = (_sources_key(sources), _freeze(ws_options))
    with _CACHE_LOCK:
        ws = _CACHE.get(key)
        if ws is not None:
            _CACHE.move_to_end(key)
            return ws
    if sources == "synthetic" or sources == ("synthetic",):
        ws = thalweg.synthetic(**dict(ws_options.get("synthetic", ())))
    else:
        opts = {k: v for k, v in ws_options.items() if k != "synthetic"}
        ws = thalweg.open(sources, **opts)
    with _CACHE_LOCK:
        _CACHE[key] = ws
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return ws


def clear_cache() -> None:
    """Drops this process's cached workspaces."""
    with _CACHE_LOCK:
        _CACHE.clear()


def _plan_pair(index: int, pair: Pair, sources: Any, ws_options: Dict[str, Any],
               plan_options: Dict[str, Any]) -> PairResult:
    start, goal = pair
    try:
        ws = _workspace(sources, ws_options)
        route = ws.plan(start=start, goal=goal, **plan_options)
        return PairResult(index, start, goal, route=route)
    except thalweg.NoRoute as e:
        return PairResult(index, start, goal, error=str(e), kind="no_route")
    except (ValueError, OSError) as e:
        return PairResult(index, start, goal, error=str(e), kind="bad_input")


def _split(options: Dict[str, Any]) -> Tuple[Dict[str, Any], Dict[str, Any]]:
    ws = {k: v for k, v in options.items() if k in WORKSPACE_OPTIONS and v is not None}
    plan = {k: v for k, v in options.items() if k not in WORKSPACE_OPTIONS}
    return ws, plan


def _check_pairs(pairs: Sequence[Pair]) -> List[Pair]:
    out = []
    for i, p in enumerate(pairs):
        try:
            start, goal = p
        except (TypeError, ValueError):
            raise ValueError(f"pairs[{i}] must be ((lat, lon), (lat, lon)), got {p!r}") from None
        out.append((tuple(start), tuple(goal)))
    return out


def submit_many(pairs: Sequence[Pair], sources: Any, client: Any, **options: Any) -> List[Any]:
    """Submits one Dask task per pair and returns the futures (in input order), for
    ``dask.distributed.progress(futures)`` or ``as_completed``. See :func:`plan_many`."""
    ws_options, plan_options = _split(options)
    checked = _check_pairs(pairs)
    # Explicit keys make the tasks distinct (two equal pairs are still two rows) and readable
    # on the dashboard.
    token = format(abs(hash((_sources_key(sources), _freeze(options)))), "x")[:10]
    return [
        client.submit(_plan_pair, i, pair, sources, ws_options, plan_options,
                      key=f"thalweg-plan-{token}-{i}", pure=False)
        for i, pair in enumerate(checked)
    ]


def plan_many(pairs: Sequence[Pair], sources: Union[str, Sequence[str]],
              client: Any = None, *, as_frame: Optional[bool] = None,
              **options: Any) -> Union[List[PairResult], Any]:
    """Plans every ``(start, goal)`` pair over ``sources`` (a DEM path, a list of them, or
    ``"synthetic"`` for the demo terrain).

    ``options`` are :func:`thalweg.open` options (``crs``, ``bbox``, ``cell_size``,
    ``max_fill_cells``; ``synthetic={"width": 128, ...}`` for the demo terrain) and :meth:`thalweg.Workspace.plan` options (``planner``, ``aircraft``,
    ``valleys``, ``max_time``, ...). With ``client`` (a ``dask.distributed.Client``) each pair is
    one task; without, the pairs run serially here.

    Returns a list of :class:`PairResult` in input order, or with ``as_frame=True`` (the default
    when geopandas is installed) a GeoDataFrame with one row per pair: the route geometry, the
    metrics, and ``error``/``kind`` for failed pairs.
    """
    checked = _check_pairs(pairs)
    if client is None:
        ws_options, plan_options = _split(options)
        results = [_plan_pair(i, p, sources, ws_options, plan_options)
                   for i, p in enumerate(checked)]
    else:
        futures = submit_many(checked, sources, client, **options)
        results = client.gather(futures)
    results = sorted(results, key=lambda r: r.index)
    if as_frame is None:
        try:
            import geopandas  # noqa: F401
            as_frame = True
        except ImportError:
            as_frame = False
    return to_frame(results) if as_frame else results


def to_frame(results: Sequence[PairResult]) -> Any:
    """Results as a GeoDataFrame (EPSG:4326, lon/lat/alt lines) when geopandas is installed,
    else a pandas DataFrame with a ``geometry`` column of GeoJSON-like dicts."""
    rows = []
    for r in results:
        row: Dict[str, Any] = {
            "index": r.index,
            "start_lat": r.start[0], "start_lon": r.start[1],
            "goal_lat": r.goal[0], "goal_lon": r.goal[1],
            "ok": r.ok, "error": r.error, "kind": r.kind,
        }
        if r.route is not None:
            m = r.route.metrics
            row.update({
                "planner": r.route.planner,
                "flyable": r.route.flyable,
                "length_m": m.get("length_m"),
                "valley_deviation_m": m.get("valley_deviation_m"),
                "avg_elevation_m": m.get("avg_elevation_m"),
                "min_clearance_m": m.get("flyability", {}).get("min_clearance_m"),
                "plan_time_s": m.get("plan_time_s"),
            })
            row["geometry"] = r.route.__geo_interface__
        else:
            row["geometry"] = None
        rows.append(row)
    try:
        import geopandas as gpd
        from shapely.geometry import shape

        geoms = [None if row["geometry"] is None else shape(row["geometry"]) for row in rows]
        for row in rows:
            row.pop("geometry")
        return gpd.GeoDataFrame(rows, geometry=geoms, crs="EPSG:4326")
    except ImportError:
        import pandas as pd

        return pd.DataFrame(rows)
