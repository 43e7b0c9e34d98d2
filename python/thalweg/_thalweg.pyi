"""Type stubs of the native module ``thalweg._thalweg`` (use the ``thalweg`` package instead)."""

from typing import List, Optional, Sequence, Tuple

__version__: str

class NoRoute(Exception):
    """No route was found: unreachable goal, exhausted budget, or a stuck local planner."""

_LatLonAlt = Tuple[float, float, Optional[float]]

class Workspace:
    width: int
    height: int
    cell_size: float
    name: str
    crs: str
    transform: List[float]
    def nodata_report(self) -> str: ...
    def elevation_bytes(self) -> bytes: ...
    def from_latlon(self, lat: float, lon: float) -> Tuple[float, float]: ...
    def to_latlon(self, x: float, y: float) -> Tuple[float, float]: ...
    def elevation_at(self, lat: float, lon: float) -> Optional[float]: ...
    def demo_pair(self) -> Optional[Tuple[Tuple[float, float], Tuple[float, float]]]: ...
    def valleys(self, params_json: str) -> Tuple[str, int, bytes, bytes]: ...
    def plan(
        self,
        start: _LatLonAlt,
        goal: _LatLonAlt,
        via: Sequence[_LatLonAlt] = ...,
        aircraft_json: Optional[str] = ...,
        planner: str = ...,
        objective: str = ...,
        planner_params_json: Optional[str] = ...,
        epsilon: Optional[float] = ...,
        valleys_json: str = ...,
        max_expansions: Optional[int] = ...,
        max_time: Optional[float] = ...,
        seed: int = ...,
        start_heading: Optional[float] = ...,
        goal_heading: Optional[float] = ...,
        no_fly_json: Optional[str] = ...,
        threats_json: Optional[str] = ...,
        w_exposure: float = ...,
        avoid_detection: bool = ...,
    ) -> NativeRoute: ...

class NativeRoute:
    planner: str
    flyable: bool
    call_time_s: float
    def metrics_json(self) -> str: ...
    def columns(self) -> List[Tuple[str, bytes]]: ...
    def waypoints(self) -> List[Tuple[float, float, float]]: ...
    def export(self, extension: str) -> str: ...
    def write(self, path: str) -> None: ...

def open_workspace(
    paths: Sequence[str],
    crs: Optional[str] = ...,
    bbox: Optional[Tuple[float, float, float, float]] = ...,
    cell_size: Optional[float] = ...,
    max_fill_cells: Optional[int] = ...,
) -> Workspace: ...
def workspace_from_array(
    data: bytes,
    width: int,
    height: int,
    transform: Sequence[float],
    crs: str,
    nodata: Optional[float] = ...,
    name: Optional[str] = ...,
    cell_size: Optional[float] = ...,
    bbox: Optional[Tuple[float, float, float, float]] = ...,
    max_fill_cells: Optional[int] = ...,
) -> Workspace: ...
def synthetic_workspace(width: int = ..., height: int = ..., cell_size: float = ..., seed: int = ...) -> Workspace: ...
def route_formats() -> List[str]: ...
