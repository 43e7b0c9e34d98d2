"""thalweg: low, valley-following 3D routes for aircraft over real DEMs.

The Python face of the Rust library (the same code the ``thalweg`` command line runs)::

    import thalweg
    ws = thalweg.open("S33W070.hgt")                       # or a rasterio array: Workspace.from_array
    route = ws.plan(start=(-32.83, -69.95), goal=(-32.85, -69.60))
    route.flyable, route.metrics["length_m"]
    route.samples                                          # numpy structured array, one row per sample
    route.write("route.kml")                               # .geojson .kml .gpx .csv .plan

Planning releases the GIL. Bad input raises ``ValueError`` with the library's message; a search
that finds no route raises :class:`NoRoute` with the reason. Batch planning over many pairs, on a
Dask cluster or serially, is in :mod:`thalweg.batch`.
"""

from __future__ import annotations

import json
import os
import tempfile
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _thalweg
from ._thalweg import NoRoute

__all__ = [
    "NoRoute",
    "Workspace",
    "Valleys",
    "Route",
    "open",
    "synthetic",
    "ROUTE_FORMATS",
    "__version__",
]

__version__: str = _thalweg.__version__

#: File extensions :meth:`Route.write` and :meth:`Route.export` accept.
ROUTE_FORMATS: Tuple[str, ...] = tuple(_thalweg.route_formats())

PathLike = Union[str, "os.PathLike[str]"]
LatLon = Sequence[float]

#: dtype of :attr:`Route.samples`: one row per dense sample (spacing at most half a cell).
SAMPLE_DTYPE = np.dtype(
    [
        ("s_m", "f8"),
        ("lat", "f8"),
        ("lon", "f8"),
        ("alt_msl_m", "f8"),
        ("terrain_m", "f8"),
        ("agl_m", "f8"),
        ("heading_deg", "f8"),
        ("pitch_deg", "f8"),
        ("valley_distance_m", "f8"),
        ("x_m", "f8"),
        ("y_m", "f8"),
        ("seen_by", "f8"),
    ]
)


def _point(p: Optional[LatLon], what: str) -> Tuple[float, float, Optional[float]]:
    if p is None:
        raise ValueError(f"{what} is required as (lat, lon) or (lat, lon, alt_msl_m)")
    try:
        vals = [float(v) for v in p]
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be (lat, lon) or (lat, lon, alt_msl_m), got {p!r}") from None
    if len(vals) == 2:
        return (vals[0], vals[1], None)
    if len(vals) == 3:
        return (vals[0], vals[1], vals[2])
    raise ValueError(f"{what} must be (lat, lon) or (lat, lon, alt_msl_m), got {p!r}")


def _gdal_transform(transform: Any) -> List[float]:
    """Accepts a rasterio/affine ``Affine``, a GDAL 6-tuple, or any object with ``to_gdal()``."""
    if hasattr(transform, "to_gdal"):
        return [float(v) for v in transform.to_gdal()]
    vals = [float(v) for v in transform]
    if len(vals) == 9 and vals[6:] == [0.0, 0.0, 1.0]:
        # A 3x3 affine matrix (or an Affine iterated): a, b, c, d, e, f, 0, 0, 1.
        a, b, c, d, e, f = vals[:6]
        return [c, a, b, f, d, e]
    if len(vals) == 6:
        return vals
    raise ValueError(
        "transform must be an affine.Affine (rasterio's dataset.transform) or a GDAL "
        "6-tuple (x0, dx, rx, y0, ry, dy)"
    )


def _crs_string(crs: Any) -> str:
    """Accepts ``'EPSG:32719'``, an integer EPSG code, a rasterio/pyproj CRS, or a PROJ string."""
    if crs is None:
        raise ValueError("crs is required, e.g. 'EPSG:32719'")
    if isinstance(crs, int):
        return f"EPSG:{crs}"
    to_epsg = getattr(crs, "to_epsg", None)
    if callable(to_epsg):
        code = to_epsg()
        if code:
            return f"EPSG:{code}"
    to_proj4 = getattr(crs, "to_proj4", None)
    if callable(to_proj4):
        return str(to_proj4())
    to_string = getattr(crs, "to_string", None)
    if callable(to_string):
        return str(to_string())
    return str(crs)


class Valleys:
    """A valley map: ``mask`` (bool) and ``distance`` (float32, metres to the nearest valley
    cell) on the workspace grid, with the workspace's ``transform`` and ``crs``."""

    def __init__(self, method: str, count: int, mask: np.ndarray, distance: np.ndarray,
                 transform: Tuple[float, ...], crs: str) -> None:
        self.method = method
        self.count = count
        self.mask = mask
        self.distance = distance
        self.transform = transform
        self.crs = crs

    def __repr__(self) -> str:
        return f"Valleys(method={self.method!r}, cells={self.count}, shape={self.mask.shape})"


class Workspace:
    """A metric workspace (north-up grid in metres, a UTM zone for geographic DEMs) built once
    and shared by every :meth:`plan` on it. Valley maps are computed once per parameter set and
    kept."""

    def __init__(self, native: "_thalweg.Workspace") -> None:
        self._native = native

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_array(cls, array: Any, transform: Any, crs: Any, nodata: Optional[float] = None,
                   *, name: str = "array", cell_size: Optional[float] = None,
                   bbox: Optional[Sequence[float]] = None) -> "Workspace":
        """Builds a workspace from what rasterio gives: ``dataset.read(1)``, ``dataset.transform``
        and ``dataset.crs`` (or a numpy array, a GDAL 6-tuple and ``'EPSG:N'``). Elevations are
        metres; ``nodata`` cells (and NaN) become no-fly."""
        a = np.asarray(array)
        if a.ndim == 3 and a.shape[0] == 1:
            a = a[0]
        if a.ndim != 2:
            raise ValueError(f"array must be 2-D (rows, cols), got shape {a.shape}")
        if np.ma.isMaskedArray(array):
            a = np.ma.filled(np.ma.asarray(array).astype(np.float32), np.nan)
            if a.ndim == 3:
                a = a[0]
        data = np.ascontiguousarray(a, dtype=np.float32)
        native = _thalweg.workspace_from_array(
            data.tobytes(), int(data.shape[1]), int(data.shape[0]), _gdal_transform(transform),
            _crs_string(crs), None if nodata is None else float(nodata), name, cell_size,
            None if bbox is None else tuple(float(v) for v in bbox),
        )
        return cls(native)

    # -- properties -----------------------------------------------------------------------
    @property
    def shape(self) -> Tuple[int, int]:
        """(rows, cols) of the workspace grid."""
        return (self._native.height, self._native.width)

    @property
    def cell_size(self) -> float:
        """Cell size in metres."""
        return self._native.cell_size

    @property
    def crs(self) -> str:
        """The workspace CRS, ``EPSG:N`` when known."""
        return self._native.crs

    @property
    def transform(self) -> Tuple[float, ...]:
        """GDAL-order geotransform of the workspace grid."""
        return tuple(self._native.transform)

    @property
    def name(self) -> str:
        """The workspace's name."""
        return self._native.name

    @property
    def elevation(self) -> np.ndarray:
        """Workspace elevations (float32 metres, row 0 north, NaN = no-fly)."""
        return np.frombuffer(self._native.elevation_bytes(), dtype=np.float32).reshape(self.shape)

    @property
    def nodata_report(self) -> Dict[str, int]:
        """How many source cells were nodata, filled, or left no-fly."""
        return json.loads(self._native.nodata_report())

    def to_latlon(self, x: float, y: float) -> Tuple[float, float]:
        """Lat/lon of workspace metres (east, north of the SW corner)."""
        return self._native.to_latlon(float(x), float(y))

    def from_latlon(self, lat: float, lon: float) -> Tuple[float, float]:
        """Workspace metres of a lat/lon (``ValueError`` off the map)."""
        return self._native.from_latlon(float(lat), float(lon))

    def elevation_at(self, lat: float, lon: float) -> Optional[float]:
        """Terrain elevation (bilinear) at a lat/lon; None over no-fly cells."""
        return self._native.elevation_at(float(lat), float(lon))

    def demo_pair(self) -> Optional[Tuple[Tuple[float, float], Tuple[float, float]]]:
        """The start and goal ``thalweg demo`` would pick here: two far-apart valley points,
        ``((lat, lon), (lat, lon))``, or None when the default detector finds no valleys."""
        pair = self._native.demo_pair()
        return None if pair is None else (tuple(pair[0]), tuple(pair[1]))

    # -- analysis -------------------------------------------------------------------------
    def valleys(self, method: str = "curvature", **params: Any) -> Valleys:
        """Detects valleys with ``method`` (``curvature``, ``obstruction``, ``flow``,
        ``combined``); ``params`` are the detector's parameters (``sigma_m=60``,
        ``min_curvature=...``, or nested: ``curvature={"sigma_m": 60}``)."""
        payload = dict(params)
        payload["method"] = method
        m, count, mask, dist = self._native.valleys(json.dumps(payload))
        shape = self.shape
        return Valleys(
            m, count,
            np.frombuffer(mask, dtype=np.uint8).reshape(shape).astype(bool),
            np.frombuffer(dist, dtype=np.float32).reshape(shape),
            self.transform, self.crs,
        )

    def plan(self, start: LatLon, goal: LatLon, via: Iterable[LatLon] = (), *,
             aircraft: Optional[Dict[str, Any]] = None, planner: str = "hybrid-astar",
             objective: str = "default", epsilon: Optional[float] = None,
             planner_params: Optional[Dict[str, Any]] = None,
             valleys: Optional[Dict[str, Any]] = None, max_expansions: Optional[int] = None,
             max_time: Optional[float] = None, seed: int = 0,
             start_heading: Optional[float] = None,
             goal_heading: Optional[float] = None,
             no_fly: Any = None, threats: Any = None, w_exposure: float = 5.0,
             avoid_detection: bool = False) -> "Route":
        """Plans a route from ``start`` to ``goal`` (``(lat, lon)`` or ``(lat, lon, alt_msl_m)``;
        default altitude terrain + safety margin).

        ``aircraft`` holds fields of the aircraft file (``airspeed_mps``, ``max_bank_deg``,
        ``max_climb_deg``, ``safety_margin_m``, ``max_pullup_g``, ``max_pushover_g``, ...); ``planner`` one of ``hybrid-astar``,
        ``dijkstra``, ``dijkstra-valley``, ``apf``, ``trrt``, ``trrt-shortcut``; ``valleys`` the
        valley detector (``{"method": "flow"}``). Headings are compass degrees. ``via`` are
        points flown in order (one route, leg by leg, continuous in heading). ``no_fly`` are
        no-fly zones: a GeoJSON dict (FeatureCollection, Feature, Polygon, MultiPolygon; zone
        properties ``name``, ``floor_m``, ``ceiling_m``, ``reference`` ``"MSL"``/``"AGL"``), an
        object with ``__geo_interface__`` (shapely, geopandas), or a list of them; the planners
        avoid every cell a zone without floor and ceiling touches, Hybrid A* flies under a
        floor or over a ceiling (2D planners go around) and the checker tests the route exactly. ``threats`` are
        radars or observers: ``(lat, lon)``, ``(lat, lon, height_agl_m)`` or ``(lat, lon,
        height_agl_m, range_km)`` tuples, dicts with ``lat``, ``lon`` and optional
        ``height_agl_m`` (default 10), ``range_km`` (30), ``name``, ``weight`` (1), a GeoJSON
        dict of Points (the ``--threats`` file format), an object with ``__geo_interface__``, or
        a list of these. Each flown metre seen costs ``w_exposure`` × the threat's weight;
        ``avoid_detection=True`` forbids being seen at all. The route's ``metrics`` then carry
        the exposure and ``samples`` a ``seen_by`` count. Raises ``ValueError`` for bad input and
        :class:`NoRoute` when no route is found."""
        vias = [_point(p, f"via[{i}]") for i, p in enumerate(via)]
        native = self._native.plan(
            _point(start, "start"), _point(goal, "goal"), vias,
            None if aircraft is None else json.dumps(aircraft), planner, objective,
            None if planner_params is None else json.dumps(planner_params), epsilon,
            json.dumps(valleys or {}), max_expansions, max_time, int(seed),
            start_heading, goal_heading, _zones_json(no_fly), _threats_json(threats),
            float(w_exposure), bool(avoid_detection),
        )
        return Route(native)

    def __repr__(self) -> str:
        rows, cols = self.shape
        return (f"Workspace({self.name!r}, {rows} x {cols} cells of {self.cell_size:.1f} m, "
                f"{self.crs})")

    def __reduce__(self) -> Any:
        raise TypeError(
            "a Workspace holds native rasters and is not pickled; open it where it is used "
            "(thalweg.batch caches one per worker)"
        )


class Route:
    """A planned route: dense samples, the independent checker's verdict, metrics and exports.

    Routes pickle (for Dask): the pickle carries the samples, metrics and every export format
    rendered, so :meth:`write` works on the receiving side too."""

    def __init__(self, native: Optional["_thalweg.NativeRoute"] = None) -> None:
        self._native = native
        self._samples: Optional[np.ndarray] = None
        self._metrics: Optional[Dict[str, Any]] = None
        self._stats: Optional[Dict[str, Any]] = None
        self._exports: Dict[str, str] = {}
        self._waypoints: Optional[List[Tuple[float, float, float]]] = None
        self._planner = native.planner if native is not None else ""
        self._flyable = native.flyable if native is not None else False
        self._call_time_s = native.call_time_s if native is not None else float("nan")

    def _load_metrics(self) -> None:
        if self._metrics is None:
            assert self._native is not None
            d = json.loads(self._native.metrics_json())
            self._metrics, self._stats = d["metrics"], d["stats"]

    @property
    def planner(self) -> str:
        """The planner that made it."""
        return self._planner

    @property
    def flyable(self) -> bool:
        """The flyability checker's verdict (turn radius, climb/dive, clearance, map)."""
        return self._flyable

    @property
    def metrics(self) -> Dict[str, Any]:
        """The paper's metrics and the flyability details (``length_m``,
        ``valley_deviation_m``, ``avg_elevation_m``, ``flyability``, ...)."""
        self._load_metrics()
        assert self._metrics is not None
        return self._metrics

    @property
    def stats(self) -> Dict[str, Any]:
        """Search statistics (``expanded``, ``plan_time_s``, ``preprocess_time_s``, ``cost``)."""
        self._load_metrics()
        assert self._stats is not None
        return self._stats

    @property
    def call_time_s(self) -> float:
        """Wall time of the native planning call (s)."""
        return self._call_time_s

    @property
    def samples(self) -> np.ndarray:
        """Dense samples as a numpy structured array (:data:`SAMPLE_DTYPE`)."""
        if self._samples is None:
            assert self._native is not None
            cols = dict(self._native.columns())
            n = len(cols["s_m"]) // 8
            out = np.empty(n, dtype=SAMPLE_DTYPE)
            for name in SAMPLE_DTYPE.names or ():
                out[name] = np.frombuffer(cols[name], dtype=np.float64)
            self._samples = out
        return self._samples

    @property
    def waypoints(self) -> List[Tuple[float, float, float]]:
        """Mission waypoints ``(lat, lon, alt_msl_m)``."""
        if self._waypoints is None:
            assert self._native is not None
            self._waypoints = list(self._native.waypoints())
        return self._waypoints

    def to_pandas(self) -> Any:
        """The samples as a ``pandas.DataFrame`` (needs pandas)."""
        try:
            import pandas as pd
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("Route.to_pandas needs pandas: pip install pandas") from e
        return pd.DataFrame(self.samples)

    def export(self, fmt: str) -> str:
        """The route as text in a format named by its extension (see :data:`ROUTE_FORMATS`)."""
        key = fmt.lower().lstrip(".")
        if key == "json":
            key = "geojson"
        if key not in self._exports:
            if self._native is None:
                raise ValueError(f"format {fmt!r}: expected one of {', '.join(ROUTE_FORMATS)}")
            self._exports[key] = self._native.export(key)
        return self._exports[key]

    def to_geojson(self) -> str:
        """The GeoJSON FeatureCollection written by ``thalweg plan -o route.geojson``."""
        return self.export("geojson")

    @property
    def __geo_interface__(self) -> Dict[str, Any]:
        """A GeoJSON LineString (lon, lat, alt MSL) for shapely, geopandas and friends."""
        s = self.samples
        return {
            "type": "LineString",
            "coordinates": [
                (float(lon), float(lat), float(z))
                for lon, lat, z in zip(s["lon"], s["lat"], s["alt_msl_m"])
            ],
        }

    def write(self, path: PathLike) -> None:
        """Writes the route; the format follows the extension (``.geojson``, ``.json``,
        ``.kml``, ``.gpx``, ``.csv``, ``.plan``). Written atomically."""
        path = os.fspath(path)
        if self._native is not None:
            self._native.write(path)
            return
        ext = os.path.splitext(path)[1]
        text = self.export(ext)
        folder = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(prefix=".thalweg-", dir=folder)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise

    def __getstate__(self) -> Dict[str, Any]:
        state = {
            "planner": self.planner,
            "flyable": self.flyable,
            "call_time_s": self._call_time_s,
            "samples": self.samples,
            "metrics": self.metrics,
            "stats": self.stats,
            "waypoints": self.waypoints,
            "exports": {f: self.export(f) for f in ROUTE_FORMATS},
        }
        return state

    def __setstate__(self, state: Dict[str, Any]) -> None:
        self._native = None
        self._planner = state["planner"]
        self._flyable = state["flyable"]
        self._call_time_s = state["call_time_s"]
        self._samples = state["samples"]
        self._metrics = state["metrics"]
        self._stats = state["stats"]
        self._waypoints = state["waypoints"]
        self._exports = dict(state["exports"])

    def __repr__(self) -> str:
        m = self.metrics
        return (f"Route({self.planner}, {m['length_m']:.0f} m, valley deviation "
                f"{m['valley_deviation_m']:.0f} m, flyable={self.flyable})")


def _zones_json(no_fly: Any) -> Optional[str]:
    """No-fly zones as one GeoJSON FeatureCollection (text), or None."""
    if no_fly is None:
        return None
    items = list(no_fly) if isinstance(no_fly, (list, tuple)) else [no_fly]
    feats = []
    for i, z in enumerate(items):
        g = getattr(z, "__geo_interface__", z)
        if not isinstance(g, dict):
            raise ValueError(f"no_fly[{i}]: expected a GeoJSON dict or an object with "
                             f"__geo_interface__, got {type(z).__name__}")
        kind = g.get("type")
        if kind == "FeatureCollection":
            feats.extend(g.get("features") or [])
        elif kind == "Feature":
            feats.append(g)
        else:
            feats.append({"type": "Feature", "properties": {}, "geometry": g})
    return json.dumps({"type": "FeatureCollection", "features": feats})


def _threats_json(threats: Any) -> Optional[str]:
    """Threats as one GeoJSON FeatureCollection of Points (text), or None."""
    if threats is None:
        return None
    geo = getattr(threats, "__geo_interface__", threats)
    if isinstance(geo, dict) and geo.get("type") in ("FeatureCollection", "Feature", "Point"):
        items: List[Any] = [geo]
    elif isinstance(threats, tuple) and threats and isinstance(threats[0], (int, float)):
        items = [threats]
    else:
        items = list(threats)
    feats = []
    for i, t in enumerate(items):
        g = getattr(t, "__geo_interface__", t)
        if isinstance(g, dict) and g.get("type") == "FeatureCollection":
            feats.extend(g.get("features") or [])
        elif isinstance(g, dict) and g.get("type") == "Feature":
            feats.append(g)
        elif isinstance(g, dict) and g.get("type") == "Point":
            feats.append({"type": "Feature", "properties": {}, "geometry": g})
        elif isinstance(g, dict):
            if "lat" not in g or "lon" not in g:
                raise ValueError(f"threats[{i}]: a dict needs 'lat' and 'lon', got {sorted(g)}")
            props = {k: v for k, v in g.items() if k not in ("lat", "lon")}
            feats.append({"type": "Feature", "properties": props,
                          "geometry": {"type": "Point",
                                       "coordinates": [float(g["lon"]), float(g["lat"])]}})
        elif isinstance(g, (tuple, list)) and 2 <= len(g) <= 4:
            lat, lon = float(g[0]), float(g[1])
            props = {}
            if len(g) >= 3:
                props["height_agl_m"] = float(g[2])
            if len(g) == 4:
                props["range_km"] = float(g[3])
            feats.append({"type": "Feature", "properties": props,
                          "geometry": {"type": "Point", "coordinates": [lon, lat]}})
        else:
            raise ValueError(f"threats[{i}]: expected (lat, lon[, height_agl_m[, range_km]]), "
                             f"a dict, or GeoJSON; got {t!r}")
    return json.dumps({"type": "FeatureCollection", "features": feats})


def open(sources: Union[PathLike, Sequence[PathLike]], crs: Optional[Any] = None,
         bbox: Optional[Sequence[float]] = None, *, cell_size: Optional[float] = None,
         max_fill_cells: Optional[int] = None) -> Workspace:
    """Opens a DEM (GeoTIFF, SRTM ``.hgt``, ESRI ASCII ``.asc``, ``.npz``) and builds its
    workspace. ``crs`` names the CRS of a raster that carries none (``'EPSG:21781'``); ``bbox``
    crops to ``(south, west, north, east)`` degrees; ``cell_size`` sets the workspace cell size in
    metres."""
    if isinstance(sources, (str, bytes)) or hasattr(sources, "__fspath__"):
        paths = [os.fspath(sources)]  # type: ignore[arg-type]
    else:
        paths = [os.fspath(p) for p in sources]
    native = _thalweg.open_workspace(
        paths, None if crs is None else _crs_string(crs),
        None if bbox is None else tuple(float(v) for v in bbox), cell_size, max_fill_cells,
    )
    return Workspace(native)


def synthetic(width: int = 256, height: int = 256, cell_size: float = 60.0,
              seed: int = 7) -> Workspace:
    """The eroded synthetic mountain range of ``thalweg demo`` (needs no data)."""
    return Workspace(_thalweg.synthetic_workspace(width, height, cell_size, seed))
