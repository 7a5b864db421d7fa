"""Head config files: the bundled examples load; every mistake is one line with file:line."""

from __future__ import annotations

import math

import pytest
from _hardware_support import ROOT

from fuzzytune.errors import HeadError
from fuzzytune.hardware.config import (
    AXES,
    AxisConfig,
    load_head_config,
    loads_head_config,
)

AXES_TOML = "\n".join(
    f"[axes.{a}]\nnode_id = {i + 1}\ncounts_per_deg = 100.0\n" for i, a in enumerate(AXES)
)
BASE = f'name = "t"\n[cameras]\nsource = "sim"\n[sim]\nscene = "plane"\n{AXES_TOML}'


@pytest.mark.parametrize("name", ["sim-head.toml", "example-canopen.toml"])
def test_bundled_head_files_load(name):
    cfg = load_head_config(ROOT / "heads" / name)
    assert set(cfg.axes) == set(AXES)
    assert len({a.node_id for a in cfg.axes.values()}) == 4
    assert cfg.mode_code in (1, 8)


def test_minimal_file_gets_defaults():
    cfg = loads_head_config(BASE, "h.toml")
    assert cfg.canopen.mode == "pp" and cfg.mode_code == 1
    assert cfg.bus.interface == "virtual"
    assert math.isinf(cfg.guard.max_step_deg)


def test_counts_round_trip_with_direction():
    a = AxisConfig(name="right", node_id=4, counts_per_deg=1000.0, direction=-1, zero_deg=1.5)
    assert a.to_counts(2.0) == -500
    assert a.to_deg(-500) == pytest.approx(2.0)
    assert a.to_deg(a.to_counts(-3.25)) == pytest.approx(-3.25)
    assert a.floor_deg == 0.0  # a vergence axis never below 0 even with min_deg = -90


def _error(text: str) -> str:
    with pytest.raises(HeadError) as info:
        loads_head_config(text, "head.toml")
    return str(info.value)


def test_missing_axis_is_named():
    text = BASE.replace("[axes.tilt]\nnode_id = 2\ncounts_per_deg = 100.0\n", "")
    assert "head.toml" in _error(text) and "axes.tilt: expected a table" in _error(text)


def test_wrong_type_names_line_and_key():
    text = BASE.replace("node_id = 3", 'node_id = "three"')
    msg = _error(text)
    line = text.splitlines().index('node_id = "three"') + 1
    assert msg == f"head.toml:{line}: axes.left.node_id: expected integer, got 'three'"


def test_node_id_range_and_duplicates():
    assert "expected integer <= 127, got 200" in _error(
        BASE.replace("node_id = 1\n", "node_id = 200\n")
    )
    msg = _error(BASE.replace("node_id = 4", "node_id = 3"))
    assert "axes.right.node_id: expected a node id not used by axes.left, got 3" in msg


def test_unknown_key_suggests():
    msg = _error(BASE.replace("[sim]\n", "[sim]\nscnee = 1\n"))
    assert "sim.scnee: unknown key (did you mean 'scene'?)" in msg


def test_bad_mode_and_limits():
    msg = _error('[canopen]\nmode = "velocity"\n' + BASE)
    assert "canopen.mode: expected one of 'pp', 'csp', got 'velocity'" in msg
    msg = _error(BASE.replace("[axes.pan]\n", "[axes.pan]\nmin_deg = 5.0\nmax_deg = -5.0\n"))
    assert "axes.pan.max_deg: expected a number > min_deg (5)" in msg


def test_every_problem_reported_at_once():
    text = BASE.replace("node_id = 1", "node_id = 0").replace("counts_per_deg = 100.0\n", "", 1)
    lines = _error(text).splitlines()
    assert len(lines) == 2 and all(line.startswith("head.toml:") for line in lines)


def test_opencv_cameras_need_geometry():
    msg = _error(BASE.replace('source = "sim"', 'source = "opencv"'))
    assert "cameras.baseline_m: expected a number > 0 for opencv cameras" in msg


def test_not_toml_and_missing_file(tmp_path):
    assert _error("name = ").startswith("head.toml:1: head file: invalid TOML")
    with pytest.raises(HeadError, match="nope.toml: head file:") as err:
        load_head_config(tmp_path / "nope.toml")
    assert "\n" not in str(err.value)
