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
    msg = _error("name = ")
    assert msg.startswith("head.toml:1: head file: ") and "TOML" in msg and "\n" not in msg
    with pytest.raises(HeadError, match="nope.toml: head file:") as err:
        load_head_config(tmp_path / "nope.toml")
    assert "\n" not in str(err.value)


# ------------------------------------------------------------- numbers that reach the bus
def _in(table: str, line: str, text: str = BASE) -> str:
    """``text`` with ``line`` added at the top of ``[table]`` (created when missing)."""
    header = f"[{table}]\n"
    if header in text:
        return text.replace(header, header + line + "\n", 1)
    return f"{text}\n{header}{line}\n"


@pytest.mark.parametrize(
    ("table", "line", "expected"),
    [  # heartbeat times are UNSIGNED16 ms (0x1016/0x1017)
        ("canopen", "heartbeat_period_s = 70", "heartbeat_period_s: expected number <= 65.535"),
        ("canopen", "heartbeat_timeout_s = 1e9", "heartbeat_timeout_s: expected number <= 65.535"),
        ("canopen", "heartbeat_period_s = 1e-5", "expected a number >= 0.001 (1 ms)"),
        # PP velocity/acceleration are UNSIGNED32 counts/s (0x6081, 0x6083)
        ("canopen", "profile_acceleration_deg_s2 = 1e12", "within UNSIGNED32 counts/s^2"),
        # timeouts that would overflow a thread wait
        ("canopen", "sdo_timeout_s = 1e300", "sdo_timeout_s: expected number <= 3600"),
        ("guard", "watchdog_s = 1e300", "watchdog_s: expected number <= 3600"),
        ("canopen", "sync_period_s = 5.0", "sync_period_s: expected number <= 1"),
        ("canopen", "master_node_id = 3", "expected a node id no axis uses, got 3 (axes.left"),
        ("canopen", "master_node_id = 128", "master_node_id: expected integer <= 127"),
        ("bus", "bitrate = 2000000", "bus.bitrate: expected integer <= 1e+06"),
        # integers past int64 are refused by the reader itself (fuzzytune._files), naming the key
        ("bus", "bitrate = 100000000000000000000000", "bus.bitrate: expected an integer from"),
        ("cameras", "window_px = 100000", "cameras.window_px: expected integer <= 4096"),
        ("cameras", "window_px = " + "9" * 400, "window_px: expected an integer from"),
    ],
)
def test_numbers_reaching_fixed_width_fields_are_range_checked(table, line, expected):
    msg = _error(_in(table, line))
    assert expected in msg and len(msg.splitlines()) == 1, msg


@pytest.mark.parametrize(
    ("line", "key"),
    [  # positions are INTEGER32 counts (0x607A, 0x6064)
        ("counts_per_deg = 1e300", "min_deg"),
        ("counts_per_deg = 1e8", "min_deg"),
        ("min_deg = -1e9", "min_deg"),
        ("max_deg = 3e7\ncounts_per_deg_unused = 0", None),
        ("home_deg = 1e300\nmax_deg = 1e301", "max_deg"),
    ],
)
def test_positions_must_fit_int32_counts(line, key):
    text = BASE.replace(
        "[axes.pan]\nnode_id = 1\ncounts_per_deg = 100.0\n", f"[axes.pan]\nnode_id = 1\n{line}\n"
    )
    if "counts_per_deg =" not in line:
        text = text.replace(
            "[axes.pan]\nnode_id = 1\n", "[axes.pan]\nnode_id = 1\ncounts_per_deg = 100.0\n"
        )
    msg = _error(text)
    if key is None:
        assert "counts_per_deg_unused: unknown key" in msg
        assert "axes.pan.max_deg: expected a position within INTEGER32 counts" in msg
    else:
        assert f"axes.pan.{key}: expected a position within INTEGER32 counts" in msg, msg


def test_pp_velocity_is_checked_after_the_axis_rate_cap():
    text = _in("canopen", "profile_velocity_deg_s = 1e12")
    assert loads_head_config(text, "h.toml")  # capped at max_rate_deg_s = 200 deg/s
    msg = _error(_in("axes.pan", "max_rate_deg_s = 1e12", text))
    assert "canopen.profile_velocity_deg_s: expected a value within UNSIGNED32 counts/s (" in msg
    assert msg.endswith("on axes pan") and len(msg.splitlines()) == 1


def test_tiny_counts_per_deg_is_refused():
    msg = _error(BASE.replace("counts_per_deg = 100.0", "counts_per_deg = 5e-324", 1))
    assert "axes.pan.counts_per_deg: expected number >= 0.001, got 5e-324" in msg


def test_the_bundled_files_stay_far_from_the_limits():
    for name in ("sim-head.toml", "example-canopen.toml"):
        cfg = load_head_config(ROOT / "heads" / name)
        for a in cfg.axes.values():
            assert abs(a.to_counts(a.max_deg)) < 2**31 // 100


# ------------------------------------------------------------- the file itself
@pytest.mark.parametrize(
    ("data", "expected"),
    [
        ("name = 'é'\n".encode("latin-1"), "invalid UTF-8 at byte 8 (line 1)"),
        ("name = 'x'\n".encode("utf-16"), "UTF-16"),
        (b"a = " + b"[" * 5000 + b"]" * 5000 + b"\n", "nested"),
        (b"name = 'x'\n" + b"# " + b"x" * (2 << 20) + b"\n", "head file"),
        (b"name = 'x'\x00\n", "NUL byte"),
    ],
    ids=["latin1", "utf16", "deep", "huge", "nul"],
)
def test_unreadable_head_files_are_one_line(tmp_path, data, expected):
    path = tmp_path / "head.toml"
    path.write_bytes(data)
    with pytest.raises(HeadError) as err:
        load_head_config(path)
    msg = str(err.value)
    assert msg.startswith(str(path)) and expected in msg and "\n" not in msg, msg


def test_deep_tables_by_dotted_headers_are_refused():
    text = BASE + "[" + ".".join(["x"] * 50) + "]\n"
    msg = _error(text)
    assert "nested more than" in msg


@pytest.mark.skipif(not hasattr(__import__("os"), "mkfifo"), reason="named pipes")
def test_a_directory_or_fifo_is_refused_without_blocking(tmp_path):
    import os

    with pytest.raises(HeadError, match="head file"):
        load_head_config(tmp_path)
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    with pytest.raises(HeadError, match="head file"):
        load_head_config(fifo)


# ------------------------------------------------------------- bus.options
def test_unknown_bus_options_get_a_did_you_mean():
    from fuzzytune.hardware.canopen_head import check_bus_options

    cfg = loads_head_config(_in("bus.options", "bitrat = 500000\nrx_queue_size = 8"), "h.toml")
    with pytest.raises(HeadError) as err:
        check_bus_options(cfg)
    msg = str(err.value)
    assert "h.toml: bus.options.bitrat: unknown option for interface 'virtual'" in msg
    assert "(did you mean 'bitrate'?)" in msg and "rx_queue_size" not in msg.split(";")[0]
    assert len(msg.splitlines()) == 1  # rx_queue_size is a real option of 'virtual'
    cfg = loads_head_config(_in("bus.options", "channel = 'x'"), "h.toml")
    with pytest.raises(HeadError, match=r"bus.options.channel: set it as bus.channel"):
        check_bus_options(cfg)


def test_bus_options_of_other_interfaces_are_read_from_python_can():
    from fuzzytune.hardware.canopen_head import bus_option_names

    assert {"port", "hop_limit"} <= bus_option_names("udp_multicast")
    assert "tty_baudrate" in bus_option_names("slcan")
    assert bus_option_names("no-such-interface") is None


def test_the_drives_consumer_time_leaves_room_for_the_sync_cycle():
    msg = _error(_in("canopen", "heartbeat_period_s = 0.05\nheartbeat_timeout_s = 0.055"))
    assert "heartbeat_timeout_s: expected a number > canopen.heartbeat_period_s +" in msg
    assert "(0.06), got 0.055" in msg


def test_eds_must_be_an_eds_or_dcf(tmp_path):
    (tmp_path / "d.xml").write_text("<x/>")
    text = BASE.replace("[axes.pan]\n", '[axes.pan]\neds = "d.xml"\n')
    with pytest.raises(HeadError, match=r"axes.pan.eds: expected a .eds or .dcf file, got 'd.xml'"):
        loads_head_config(text, str(tmp_path / "h.toml"))


# ----------------------------------------------------------------------------- supervision keys
def test_supervision_keys_default_and_resolve_per_axis():
    cfg = loads_head_config(BASE, "h.toml")
    a = cfg.axes["pan"]
    assert (a.supervision, a.abort_connection_option, a.revision_match) == ("auto", 2, "major")
    # node guarding timing from the heartbeat timing: 0.05 s x ceil(0.3 / 0.05) = 0.3 s
    assert (a.guard_time_s, a.life_time_factor) == (0.05, 6)
    text = BASE.replace(
        "[sim]",
        '[canopen]\nsupervision = "heartbeat"\nabort_connection_option = 3\nguard_time_s = 0.1\n'
        'revision_match = "exact"\n[sim]',
    ).replace(
        "[axes.left]\nnode_id = 3\n",
        '[axes.left]\nnode_id = 3\nsupervision = "node_guarding"\nlife_time_factor = 5\n'
        'revision_match = "none"\n',
    )
    cfg = loads_head_config(text, "h.toml")
    pan, left = cfg.axes["pan"], cfg.axes["left"]
    assert (pan.supervision, pan.abort_connection_option, pan.revision_match) == (
        "heartbeat",
        3,
        "exact",
    )
    assert (pan.guard_time_s, pan.life_time_factor) == (0.1, 3)  # ceil(0.3 / 0.1)
    assert (left.supervision, left.revision_match, left.life_time_factor) == (
        "node_guarding",
        "none",
        5,
    )
    assert left.abort_connection_option == 3 and left.guard_time_s == 0.1  # from [canopen]


@pytest.mark.parametrize(
    ("table", "line", "expected"),
    [
        (
            "canopen",
            "abort_connection_option = 0",
            "canopen.abort_connection_option: expected one"
            " of 1 (fault), 2 (disable voltage), 3 (quick stop), got 0 (0 = no reaction: the drive"
            " would go on when fuzzytune dies)",
        ),
        (
            "axes.tilt",
            "abort_connection_option = -1",
            "axes.tilt.abort_connection_option: expected"
            " one of 1 (fault), 2 (disable voltage), 3 (quick stop), got -1",
        ),
        (
            "canopen",
            'supervision = "guarding"',
            "canopen.supervision: expected one of 'auto',"
            " 'heartbeat', 'node_guarding', got 'guarding'",
        ),
        (
            "axes.pan",
            'revision_match = "minor"',
            "axes.pan.revision_match: expected one of 'major', 'exact', 'none', got 'minor'",
        ),
        ("canopen", "guard_time_s = 70.0", "canopen.guard_time_s: expected number <= 65.535"),
        ("canopen", "guard_time_s = 0.0005", "canopen.guard_time_s: expected number >= 0.001"),
        (
            "axes.pan",
            "life_time_factor = 256",
            "axes.pan.life_time_factor: expected integer <= 255",
        ),
        ("axes.pan", "life_time_factor = 0", "axes.pan.life_time_factor: expected integer >= 1"),
        (
            "axes.pan",
            "life_time_factor = 1",
            "axes.pan.life_time_factor: expected guard_time_s x"
            " life_time_factor (0.05 x 1 = 0.05 s) > guard_time_s + canopen.sync_period_s (0.06 s)",
        ),
    ],
)
def test_supervision_keys_are_range_checked_in_one_line(table, line, expected):
    if table == "canopen":
        text = BASE.replace("[sim]", f"[canopen]\n{line}\n[sim]")
    else:
        header = f"[{table}]\n"
        text = BASE.replace(header, header + line + "\n", 1)
    msg = _error(text)
    assert len(msg.splitlines()) == 1 and msg.startswith("head.toml:") and expected in msg, msg


def test_a_too_short_life_time_in_canopen_is_named_once():
    text = BASE.replace("[sim]", "[canopen]\nguard_time_s = 0.05\nlife_time_factor = 1\n[sim]")
    msg = _error(text)
    assert msg.count("life_time_factor") == 2 and len(msg.splitlines()) == 1
    assert "canopen.life_time_factor: expected" in msg


def test_the_sync_source_is_a_head_file_key_checked_in_one_line():
    assert loads_head_config(BASE).canopen.sync == "auto"
    cfg = loads_head_config(_in("canopen", 'sync = "periodic"\nsync_period_s = 0.004'))
    assert (cfg.canopen.sync, cfg.canopen.sync_period_s) == ("periodic", 0.004)
    msg = _error(_in("canopen", 'sync = "kernel"'))
    assert msg == (
        "head.toml:23: canopen.sync: expected one of 'auto', 'thread', 'periodic', got 'kernel'"
    )
    assert _error(_in("canopen", "sync = 5")).endswith("canopen.sync: expected string, got 5")
    assert "canopen.sync_period_s: expected number <= 1" in _error(
        _in("canopen", "sync_period_s = 2.0")
    )


def test_make_head_and_canopen_head_take_the_sync_source_from_the_head_file():
    import dataclasses

    from fuzzytune.hardware.backends import make_head
    from fuzzytune.hardware.canopen_head import CanopenHead, sync_plan

    cfg = loads_head_config(_in("canopen", 'sync = "thread"'))
    assert make_head(cfg, arm=True).sync == "thread"  # no bus opened: built, not opened
    assert CanopenHead(cfg, sync="periodic").sync == "periodic"  # the argument wins
    assert sync_plan(cfg)["source"] == "thread"
    auto = dataclasses.replace(cfg, canopen=dataclasses.replace(cfg.canopen, sync="auto"))
    assert sync_plan(auto)["source"] == "thread"  # virtual: python-can's would be a thread
    socketcan = dataclasses.replace(auto, bus=dataclasses.replace(auto.bus, interface="socketcan"))
    plan = sync_plan(socketcan)
    assert plan["source"] == "periodic" and "natively" in str(plan["line"])
