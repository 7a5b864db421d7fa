"""The closed loop on a head: frozen controller + sim cameras + CANopen to 4 simulated drives.

Fault injection mid-run (EMCY, heartbeat loss, stuck encoder, dropped PDOs, camera failure,
commands past the limits, SIGINT, SIGKILL): the run stops in order, the drives end disabled,
and the recording and the CAN log read back.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import can
import cv2
import numpy as np
import pytest
from _hardware_support import ROOT, SIM_HEAD, fast_config, freeze_creeping, leak_check

from fuzzytune import frozen
from fuzzytune.errors import HeadError
from fuzzytune.export.freeze import freeze
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.hardware.cia402 import PowerState
from fuzzytune.hardware.loop import run_head
from fuzzytune.recordings.format import read_recording


@pytest.fixture(autouse=True)
def _no_leaks():
    yield from leak_check()


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    """The paper's controller as the robot runs it: a frozen artifact. Its table is built to
    0.1 deg instead of the default 0.045 (a 212 x 214 table in about a second instead of
    453 x 480 in several): the head loop runs any artifact the same way, and the table's
    fidelity is the freezer's own tests' business."""
    path = tmp_path_factory.mktemp("ctrl") / "paper.frozen.json"
    freeze(load_rulebase(ROOT / "rulebases" / "vergence-paper.toml"), path, max_error_deg=0.1)
    return frozen.load(path)


@pytest.fixture(scope="module")
def creeping(tmp_path_factory):
    """A frozen controller that always verges by 0.05 deg: never converges (for kill tests)."""
    return freeze_creeping(tmp_path_factory.mktemp("ctrl") / "creep.frozen.json")


class Hook:
    """Wrap a controller; call ``action(drives)`` at its ``at``-th evaluation."""

    def __init__(self, ctrl, at, action):
        self.ctrl, self.at, self.action, self.n = ctrl, at, action, 0
        self.input_names = ctrl.input_names
        self.drives = None
        self.head = None

    def step(self, **inputs):
        self.n += 1
        if self.n == self.at:
            self.action(self.drives)
            time.sleep(0.03)
        return self.ctrl.step(**inputs)

    def ready(self, head, drives):
        self.drives = drives
        self.head = head


class Constant:
    input_names = ("zncc", "depth")

    def __init__(self, value):
        self.value = value

    def step(self, **inputs):
        return self.value


def run(ctrl, tmp_path, cfg=None, **kw):
    cfg = cfg or fast_config()
    kw.setdefault("scene", "person")
    kw.setdefault("arm", True)
    kw.setdefault("start_theta_deg", 8.0)
    return run_head(ctrl, cfg, tmp_path / "out", on_ready=getattr(ctrl, "ready", None), **kw)


def final_states(result_drives):
    return {name: d.state for name, d in result_drives.drives.items()}


@pytest.mark.parametrize("mode", ["csp", "pp"])
def test_full_loop_over_canopen_converges(paper, tmp_path, mode):
    result = run(paper, tmp_path, fast_config(canopen={"mode": mode}), max_steps=30)
    assert result.reason == "converged", result.message
    rec = read_recording(result.recording)
    assert rec.kind == "run" and len(rec.steps) == result.steps
    gt = rec.ground_truth_deg[0]
    assert abs(result.final_theta_deg - gt) < 1.0  # the paper's controller stops at high ZNCC
    zncc = rec.steps["zncc"].to_numpy()
    assert zncc[-1] > zncc[0] + 0.15
    assert rec.steps["theta_left_deg"].iloc[0] == pytest.approx(8.0)
    left, right = rec.frame(len(rec.steps) - 1)
    assert left.shape == (64, 64)
    frames = list(can.LogReader(str(result.can_log)))
    ids = {m.arbitration_id for m in frames}
    assert {0x80, 0x181, 0x182, 0x183, 0x184, 0x201, 0x202, 0x203, 0x204} <= ids
    # the run ends with "disable voltage" (controlword 0) to every drive
    last_rpdo = {m.arbitration_id: m for m in frames if 0x201 <= m.arbitration_id <= 0x204}
    assert all(m.data[:2] == b"\x00\x00" for m in last_rpdo.values())


def test_loop_without_can_matches(paper, tmp_path):
    result = run(paper, tmp_path, backend="sim", max_steps=30)
    assert result.reason == "converged" and result.can_log is None


def test_dry_run_moves_nothing(paper, tmp_path):
    result = run(paper, tmp_path, arm=False, max_steps=12)
    assert result.reason == "max_steps", result.message  # not mistaken for a stuck encoder
    rec = read_recording(result.recording)
    assert (rec.steps["theta_left_deg"] == 8.0).all()
    assert result.steps == 12 and rec.steps["command_step_deg"].abs().max() > 0


def test_drive_fault_with_emcy_mid_run(paper, tmp_path):
    hook = Hook(paper, 3, lambda d: d["left"].inject_fault(0x2310))
    result = run(hook, tmp_path, max_steps=30)
    assert result.reason == "stopped"
    assert "axis left (node 3)" in result.message and "over-current" in result.message
    assert read_recording(result.recording).steps["step"].tolist() == [0, 1, 2]
    states = final_states(hook.drives)
    assert states["left"] is PowerState.FAULT
    assert {states[a] for a in ("pan", "tilt", "right")} == {PowerState.SWITCH_ON_DISABLED}


def test_heartbeat_loss_mid_run(paper, tmp_path):
    def lose(drives):
        drives["right"].stop_heartbeat()
        time.sleep(0.25)

    hook = Hook(paper, 2, lose)
    result = run(hook, tmp_path, max_steps=30)
    assert result.reason == "stopped" and "heartbeat lost" in result.message
    assert final_states(hook.drives)["left"] is PowerState.SWITCH_ON_DISABLED


def test_stuck_encoder_mid_run(paper, tmp_path):
    hook = Hook(paper, 1, lambda d: d["left"].freeze_encoder())
    result = run(hook, tmp_path, max_steps=30, start_theta_deg=12.0)
    assert result.reason == "stopped" and "stuck encoder on left" in result.message


def test_dropped_pdos_are_counted_and_tolerated(paper, tmp_path):
    """Two TPDOs the tilt drive does not send are counted, and the run goes on (the exact
    count, frame by frame: test_dropped_tpdos_are_counted; here, on a loaded machine, late
    frames of any axis add to the run's total)."""
    seen = []

    def drop(drives):
        drives["tilt"].drop_tpdos(2)
        # the loop goes on once the master has seen the gap (on a loaded machine the SYNCs
        # that the drive leaves unanswered may come later than the loop's next steps)
        deadline = time.monotonic() + 5.0
        while hook.head.health().lost_frames["tilt"] < 2 and time.monotonic() < deadline:
            time.sleep(0.002)
        seen.append(hook.head.health().lost_frames["tilt"])

    hook = Hook(paper, 2, drop)
    result = run(hook, tmp_path, cfg=fast_config(guard={"max_lost_frames": 1000}), max_steps=30)
    assert result.reason == "converged", result.message
    assert seen and seen[0] >= 2, seen
    assert result.lost_frames >= 2
    assert read_recording(result.recording).steps["lost_frames"].max() >= 2


def test_dropped_pdos_past_the_limit_stop(paper, tmp_path):
    hook = Hook(paper, 2, lambda d: d["tilt"].drop_tpdos(3))
    cfg = fast_config(guard={"max_lost_frames": 1})
    result = run(hook, tmp_path, cfg, max_steps=30)
    assert result.reason == "stopped" and "frames lost" in result.message


@pytest.mark.parametrize(("value", "bound"), [(-50.0, 20.0), (50.0, 0.0)])
def test_commands_past_the_limits_are_clipped(tmp_path, value, bound):
    cfg = fast_config(guard={"max_step_deg": float("inf")}, loop={"settle_timeout_s": 0.3})
    result = run(Constant(value), tmp_path, cfg, max_steps=3, start_theta_deg=5.0)
    rec = read_recording(result.recording)
    assert result.reason == "max_steps" and rec.steps["clipped"].all()
    assert rec.steps["target_left_deg"].tolist() == [bound] * 3
    assert rec.steps["theta_left_deg"].iloc[-1] == pytest.approx(bound, abs=0.05)
    assert (rec.steps["theta_left_deg"] >= -1e-9).all()


def _video(path, n, seed):
    rng = np.random.default_rng(seed)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (160, 120), False)
    assert w.isOpened()
    base = (rng.random((120, 160)) * 255).astype(np.uint8)
    for i in range(n):
        w.write(np.roll(base, i, axis=1))
    w.release()


def test_camera_grab_failure_stops_cleanly(paper, tmp_path):
    _video(tmp_path / "l.avi", 3, 1)
    _video(tmp_path / "r.avi", 3, 2)  # uncorrelated: the controller keeps moving
    cfg = fast_config()
    cams = dataclasses.replace(
        cfg.cameras,
        source="opencv",
        left=str(tmp_path / "l.avi"),
        right=str(tmp_path / "r.avi"),
        baseline_m=0.1,
        f_px=200.0,
        window_px=32,
        grab_retries=1,
    )
    cfg = dataclasses.replace(cfg, cameras=cams)
    result = run(paper, tmp_path, cfg, scene=None, max_steps=10)
    assert result.reason == "stopped" and "grab failed 2 times" in result.message
    rec = read_recording(result.recording)
    assert len(rec.steps) == 3 and rec.meta["head"]["cameras"]["left"]["width_px"] == 160


def _signal_head(folder):
    """The sim head with generous supervision (heartbeat timeout 1 s, watchdog 3 s): the
    signal tests run real processes, two at once, on a loaded machine, and test the signals,
    not the timing (a starved process would stop its own run before the signal)."""
    text = SIM_HEAD.read_text()
    for old, new in (
        ("heartbeat_timeout_s = 0.2 ", "heartbeat_timeout_s = 1.0 "),
        ("watchdog_s = 0.5 ", "watchdog_s = 3.0 "),
        ("max_lost_frames = 50", "max_lost_frames = 1000000"),
        ("sdo_timeout_s = 0.3", "sdo_timeout_s = 1.0"),
        ("state_timeout_s = 0.5", "state_timeout_s = 1.5"),
        ('eds = "drives/', f'eds = "{SIM_HEAD.parent / "drives"}/'),
    ):
        assert old in text, old
        text = text.replace(old, new)
    path = folder / "signal-head.toml"
    path.write_text(text)
    return path


def _cli(creeping, out, *extra, head=SIM_HEAD):
    cmd = [
        sys.executable,
        "-m",
        "fuzzytune",
        "run",
        "--controller",
        str(creeping),
        "--head",
        str(head),
        "--sim",
        "plane",
        "--arm",
        "--steps",
        "100000",
        "--start-deg",
        "0",
        "--out",
        str(out),
        *extra,
    ]
    return subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _wait_rows(folder, n, proc, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    steps = folder / "recording" / "steps.csv"
    while time.monotonic() < deadline:
        if steps.exists() and steps.read_text().count("\n") > n:
            return
        if proc.poll() is not None:
            raise AssertionError(f"run ended early: {proc.communicate()}")
        time.sleep(0.05)
    proc.kill()
    raise AssertionError("the run did not record steps in time")


@pytest.fixture(scope="module")
def killed_and_interrupted(creeping, tmp_path_factory):
    """Two real ``fuzzytune run`` processes started together (their start-up, mostly
    imports, overlaps): one killed with SIGKILL, one interrupted with SIGINT, each after a
    few recorded steps. Returns ``{"kill": (folder, proc), "int": (folder, proc, out, err)}``."""
    base = tmp_path_factory.mktemp("signals")
    head = _signal_head(base)
    procs = {
        "kill": _cli(creeping, base / "k", head=head),
        "int": _cli(creeping, base / "c", head=head),
    }
    out: dict[str, tuple] = {}
    try:
        _wait_rows(base / "k", 5, procs["kill"])
        procs["kill"].send_signal(signal.SIGKILL)
        procs["kill"].communicate()
        out["kill"] = (base / "k", procs["kill"])
        if os.name == "posix":
            _wait_rows(base / "c", 3, procs["int"])
            procs["int"].send_signal(signal.SIGINT)
            stdout, stderr = procs["int"].communicate(timeout=30)
            out["int"] = (base / "c", procs["int"], stdout, stderr)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    return out


def test_sigkill_mid_run_leaves_readable_recording_and_can_log(killed_and_interrupted):
    folder, _ = killed_and_interrupted["kill"]
    rec = read_recording(folder / "recording")
    assert len(rec.steps) >= 5 and rec.frame(len(rec.steps) - 1)[0].shape == (64, 64)
    frames = list(can.LogReader(str(folder / "can.log")))
    assert len(frames) > 50 and any(m.arbitration_id == 0x183 for m in frames)


@pytest.mark.skipif(os.name != "posix", reason="SIGINT delivery")
def test_ctrl_c_is_a_controlled_stop(killed_and_interrupted):
    folder, proc, out, err = killed_and_interrupted["int"]
    assert proc.returncode == 130, err
    assert "interrupted" in out
    frames = list(can.LogReader(str(folder / "can.log")))
    last = {m.arbitration_id: m for m in frames if 0x201 <= m.arbitration_id <= 0x204}
    assert len(last) == 4 and all(m.data[:2] == b"\x00\x00" for m in last.values())
    assert len(read_recording(folder / "recording").steps) >= 3


def test_cli_head_commands_and_bad_input(capsys, tmp_path, creeping):
    from fuzzytune.cli.main import main

    assert main(["head", "scan", "--head", str(SIM_HEAD)]) == 0
    assert "   3  left   0x00020192  0x00000000  0x00000402" in capsys.readouterr().out
    assert main(["head", "scan", "--json", "--head", str(SIM_HEAD)]) == 0
    scanned = json.loads(capsys.readouterr().out)
    assert [n["serial"] for n in scanned["nodes"]] == [f"0x{i:08X}" for i in (1, 2, 3, 4)]
    assert scanned["missing"] == []
    assert main(["head", "info", "--json", "--head", str(SIM_HEAD)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["axes"]["left"]["state"] == "SWITCH_ON_DISABLED"
    assert info["axes"]["left"]["identity"]["product_code"] == "0x00000402"
    assert info["axes"]["left"]["tpdo"] == {
        "0x183": ["0x6041 statusword", "0x6064 position_actual"]
    }
    assert info["axes"]["left"]["object_dictionary"].endswith("fuzzytune-sim-cia402.eds")
    assert (info["sync"], info["sync_setting"], info["sync_period_s"]) == ("thread", "auto", 0.005)
    assert main(["head", "info", "--head", str(SIM_HEAD)]) == 0
    out = capsys.readouterr().out
    assert "RPDO 0x203: 0x6040 controlword, 0x607A target_position" in out
    assert "SYNC every 5 ms from fuzzytune's cycle thread (canopen.sync = 'auto')" in out
    assert main(["head", "jog", "left", "1.0", "--head", str(SIM_HEAD), "--arm"]) == 0
    assert "left: target 1.000 deg, encoder 1.000 deg" in capsys.readouterr().out
    assert main(["head", "jog", "left", "50", "--head", str(SIM_HEAD)]) == 0
    assert "dry run: would move left to 2.000 deg" in capsys.readouterr().out
    assert main(["head", "reset-fault", "--head", str(SIM_HEAD)]) == 0
    assert main(["head", "stop", "--head", str(SIM_HEAD)]) == 0
    bad = tmp_path / "bad.toml"
    bad.write_text(SIM_HEAD.read_text().replace("node_id = 4", "node_id = 400"))
    assert main(["run", "--controller", str(creeping), "--head", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"fuzzytune: error: {bad}:") and "axes.right.node_id" in err
    assert main(["run", "--controller", str(tmp_path / "none.json"), "--head", str(SIM_HEAD)]) == 2
    assert (
        main(
            [
                "run",
                "--controller",
                str(creeping),
                "--head",
                str(SIM_HEAD),
                "--sim",
                "mars",
                "--out",
                str(tmp_path / "m"),
            ]
        )
        == 2
    )
    assert "unknown scene 'mars'" in capsys.readouterr().err
    (tmp_path / "used" / "recording").mkdir(parents=True)
    (tmp_path / "used" / "recording" / "recording.json").write_text("{}")
    args = ["run", "--controller", str(creeping), "--head", str(SIM_HEAD), "--out"]
    assert main([*args, str(tmp_path / "used")]) == 2
    assert "already holds a recording" in capsys.readouterr().err
    assert not (tmp_path / "used" / "can.log").exists()


class Spy:
    """Records the inputs it is given; verges by 0.5 deg per step."""

    input_names = ("zncc", "depth", "zncc_minus_best", "step_prev", "iteration")

    def __init__(self):
        self.seen = []

    def step(self, **inputs):
        self.seen.append(inputs)
        return -0.5


def test_history_features_reach_the_controller(tmp_path):
    spy = Spy()
    result = run(spy, tmp_path, backend="sim", max_steps=5, start_theta_deg=1.0)
    z = read_recording(result.recording).steps["zncc"].to_numpy()
    assert [s["iteration"] for s in spy.seen] == [0, 1, 2, 3, 4]
    assert [s["step_prev"] for s in spy.seen] == [0.0, -0.5, -0.5, -0.5, -0.5]
    expected = [0.0] + [z[i] - z[:i].max() for i in range(1, 5)]
    assert [s["zncc_minus_best"] for s in spy.seen] == pytest.approx(expected)
    assert [s["zncc"] for s in spy.seen] == pytest.approx(z)


def test_unknown_controller_input_is_refused_before_moving(tmp_path):
    class Odd(Constant):
        input_names = ("zncc", "sharpness")

    with pytest.raises(HeadError, match="controller input 'sharpness' is not a feature"):
        run(Odd(0.0), tmp_path, backend="sim")


class GeometricDisparity:
    """Verges by the geometric correction of the measured disparity: atan(d / (2 f))."""

    input_names = ("disparity_px",)

    def __init__(self, f_px):
        self.f_px = f_px
        self.seen = []

    def step(self, **inputs):
        d = inputs["disparity_px"]
        self.seen.append(d)
        return -float(np.degrees(np.arctan(d / (2.0 * self.f_px))))


def test_disparity_input_is_measured_on_full_frames(tmp_path):
    """A disparity-driven controller gets the signed disparity and verges onto the target."""
    from fuzzytune.sim.scenes import make_scene

    f_px = make_scene("person").camera_left.f_px
    ctrl = GeometricDisparity(f_px)
    result = run(ctrl, tmp_path, backend="sim", max_steps=12, start_theta_deg=1.0)
    rec = read_recording(result.recording)
    gt = rec.ground_truth_deg[0]
    assert ctrl.seen[0] > 5.0  # diverged start: the target is nearer, positive = verge
    assert abs(result.final_theta_deg - gt) < 0.15, (result.final_theta_deg, gt)
    assert abs(ctrl.seen[-1]) < 1.0
    left, _ = rec.frame(0)
    assert left.shape == (64, 64)  # the recording keeps the central windows


def test_a_camera_that_does_not_open_is_named_in_one_line(tmp_path):
    """A missing camera source gives one line naming the head-file key and what is expected."""
    from fuzzytune.hardware.cameras import OpenCvCameras

    _video(tmp_path / "l.avi", 3, 1)
    cams = dataclasses.replace(
        fast_config().cameras,
        source="opencv",
        left=str(tmp_path / "l.avi"),
        right=str(tmp_path / "missing.avi"),
        baseline_m=0.1,
        f_px=200.0,
    )
    with pytest.raises(HeadError) as err:
        OpenCvCameras(cams)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("cameras.right = ")
    assert "missing.avi" in msg and "device index" in msg


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--start-deg", "nan"], "--start-deg: expected a vergence angle in [0, 20] deg"),
        (["--start-deg", "inf"], "got inf"),
        (["--start-deg", "1e9"], "got 1000000000.0"),
        (["--start-deg", "-1"], "got -1.0"),
        (["--can-log", "x.txt"], "x.txt: --can-log: expected a .log, .asc, .blf file"),
        (["--can-log", "EXISTING"], "--can-log: exists; pass --force"),
        (["--out", "EXISTING"], "--out: exists and is not a folder"),
        (["--out", "HEAD"], "--out: is an input"),
        (["--steps", "0"], "--steps: expected an integer >= 1"),
    ],
)
def test_run_refuses_bad_arguments_in_one_line_before_moving(
    capsys, tmp_path, creeping, extra, expected
):
    from fuzzytune.cli.main import main

    existing = tmp_path / "existing.log"
    existing.write_text("keep")
    extra = [
        str(existing) if a == "EXISTING" else str(SIM_HEAD) if a == "HEAD" else a for a in extra
    ]
    args = ["run", "--controller", str(creeping), "--head", str(SIM_HEAD), "--sim", "plane"]
    if "--out" not in extra:
        args += ["--out", str(tmp_path / "out")]
    assert main([*args, "--arm", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and len(err.splitlines()) == 1, err
    assert existing.read_text() == "keep" and not (tmp_path / "out" / "recording").exists()


def test_an_old_can_log_in_the_output_folder_is_never_replaced(tmp_path, creeping):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "can.log").write_text("last week's run")
    with pytest.raises(HeadError, match=r"can.log: CAN log: exists; choose another --out"):
        run_head(frozen.load(creeping), fast_config(), tmp_path / "out", scene="plane", arm=True)
    assert (tmp_path / "out" / "can.log").read_text() == "last week's run"


@pytest.mark.skipif(os.name != "posix", reason="signals")
def test_sigterm_is_a_controlled_stop_too(tmp_path):
    class TermAtStep3(Constant):
        n = 0

        def step(self, **inputs):
            self.n += 1
            if self.n == 3:
                os.kill(os.getpid(), signal.SIGTERM)  # as `kill PID` or systemd would
            return -0.05

    before = signal.getsignal(signal.SIGTERM)
    result = run(TermAtStep3(-0.05), tmp_path, max_steps=100)
    assert result.reason == "interrupted" and "SIGTERM" in result.message
    assert 3 <= result.steps <= 4
    assert signal.getsignal(signal.SIGTERM) is before  # handler given back


def test_a_scenes_ground_truth_is_computed_once_per_scene_and_options(monkeypatch):
    from fuzzytune.sim import head_cameras
    from fuzzytune.sim.rig import Rig

    computed = []
    original = Rig.ground_truth_deg.fget

    def counting(self):
        computed.append(type(self).__name__)
        return original(self)

    monkeypatch.setattr(Rig, "ground_truth_deg", property(counting))
    monkeypatch.setattr(head_cameras, "_GROUND_TRUTH", {})
    cfg = fast_config()
    first = head_cameras.sim_cameras(cfg, scene="plane", scene_options={"window_px": 48})
    again = head_cameras.sim_cameras(cfg, scene="plane", scene_options={"window_px": 48})
    assert len(computed) == 1 and again.ground_truth_deg == first.ground_truth_deg
    assert first.ground_truth_deg and all(isinstance(t, float) for t in first.ground_truth_deg)
    head_cameras.sim_cameras(cfg, scene="plane", scene_options={"window_px": 32})
    assert len(computed) == 2  # other options: another ground truth
