"""Shared fixtures: where the real tiles and the CLI binary are, and the demo workspace."""

import os
import pathlib
import shutil

import pytest

import thalweg

REPO = pathlib.Path(__file__).resolve().parents[2]


def data_dir() -> pathlib.Path:
    d = os.environ.get("THALWEG_DATA")
    return pathlib.Path(d) if d else REPO.parent / "shared" / "dem"


def need_tile(name: str) -> pathlib.Path:
    """The real tile ``name``; skipped with a reason when absent, failed under CI=true."""
    p = data_dir() / name
    if not p.exists():
        msg = f"real DEM tile {p} not found (set THALWEG_DATA)"
        if os.environ.get("CI") == "true":
            pytest.fail(msg + " — required when CI=true")
        pytest.skip(msg)
    return p


def cli_binary() -> pathlib.Path:
    """The thalweg command-line binary built by cargo (release preferred)."""
    env = os.environ.get("THALWEG_BIN")
    candidates = [pathlib.Path(env)] if env else []
    candidates += [REPO / "target" / "release" / "thalweg", REPO / "target" / "debug" / "thalweg"]
    for c in candidates:
        if c.exists():
            return c
    found = shutil.which("thalweg")
    if found:
        return pathlib.Path(found)
    msg = "the thalweg binary is not built (cargo build --release)"
    if os.environ.get("CI") == "true":
        pytest.fail(msg)
    pytest.skip(msg)


@pytest.fixture(scope="session")
def demo_ws() -> "thalweg.Workspace":
    return thalweg.synthetic(width=128, height=128)


@pytest.fixture(scope="session")
def demo_pair(demo_ws):
    pair = demo_ws.demo_pair()
    assert pair is not None, "the synthetic terrain has valleys"
    return pair
