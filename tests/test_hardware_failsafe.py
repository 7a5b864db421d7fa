"""Fail safe on the bus: every way the master can die ends with every drive disabled.

- any exception inside the run loop (bus-off: the master's send raises
  ``can.CanOperationError``; a dying SYNC/heartbeat thread; a controller that raises; a
  camera that raises something that is not a fuzzytune error) is a controlled stop with one
  line, never an escaped exception;
- bring-up writes each drive's reaction to losing its master (0x6007; the simulated drives
  ship 0 = "no action", as vendors' EDS files do) and reads it back, refusing a drive that
  will not take it; it arms the drive's supervision of fuzzytune — a heartbeat consumer 0x1016
  or node guarding 0x100C/0x100D — and the simulated drives implement both as CiA 301 says
  (monitoring starts with the first heartbeat / guarding request; on loss: EMCY 0x8130 and the
  0x6007 reaction), so a master cut off mid-run, or a control loop that hangs, leaves no drive
  enabled within twice the supervision timeout, for heartbeat and node guarding, PP and CSP;
  a clean close disarms the supervision first (no fault after a normal run);
- a master killed with SIGKILL in a real subprocess (python-can ``udp_multicast``, a bus
  shared between processes): every drive ends disabled, and the CAN log it wrote holds every
  frame seen on the bus until shortly before the kill (``.log`` and ``.asc``).
"""

from __future__ import annotations

import dataclasses
import os
import random
import signal
import subprocess
import sys
import time

import can
import pytest
from _hardware_support import (
    ROOT,
    fast_config,
    freeze_creeping,
    leak_check,
    supervised_config,
    supervision_timeout_s,
)

from fuzzytune.errors import HeadError, HeadInitError
from fuzzytune.hardware.canopen_head import LOOP_SILENCE_WATCHDOGS, CanopenHead
from fuzzytune.hardware.cia402 import OD, PowerState
from fuzzytune.hardware.loop import run_head
from fuzzytune.hardware.sim_drive import SimDrives

OFF = (PowerState.SWITCH_ON_DISABLED, PowerState.FAULT)  # power stage off


@pytest.fixture(autouse=True)
def _no_leaks():
    yield from leak_check()


def wait_until(cond, timeout_s=1.5, what="condition"):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.005)
    raise AssertionError(f"timed out waiting for {what}")


class Creep:
    """Verges 0.05 deg per step, never converges; runs ``action(head)`` at step ``at``."""

    input_names = ("zncc", "depth")

    def __init__(self, at=3, action=None):
        self.at, self.action, self.n, self.head = at, action, 0, None

    def ready(self, head, drives):
        self.head = head

    def step(self, **inputs):
        self.n += 1
        if self.n == self.at and self.action is not None:
            self.action(self.head)
        return -0.05


def run_with_drives(ctrl, tmp_path, *, steps=40, cfg=None):
    """run_head with drives the test owns (so it can watch them after the master is gone)."""
    cfg = cfg or fast_config()
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, drives=False))
    with SimDrives.from_config(cfg, start_deg={"left": 5.0, "right": 5.0}) as drives:
        ctrl.drives = drives  # for the action
        try:
            result = run_head(
                ctrl,
                cfg,
                tmp_path / "out",
                scene="plane",
                arm=True,
                max_steps=steps,
                on_ready=ctrl.ready,
            )
        except KeyboardInterrupt as err:  # BaseException: passes through, after the stop
            result = err
        wait_until(
            lambda: all(d.state in OFF for d in drives.drives.values()),
            what="every drive disabled",
        )
        states = {n: d.state for n, d in drives.drives.items()}
        events = {n: list(d.consumer_events) for n, d in drives.drives.items()}
    return result, states, events


def _bus_off(head):
    def send(msg, timeout=None):
        raise can.CanOperationError("bus off (simulated: the controller left the bus)")

    head.network.bus.send = send


def test_bus_off_mid_run_is_a_controlled_stop_and_the_drives_disable_themselves(tmp_path):
    result, states, events = run_with_drives(Creep(3, _bus_off), tmp_path)
    assert result.reason == "stopped" and "\n" not in result.message
    # one cause, said once (not once per axis, not once per stop step)
    assert result.message.count("bus off") == 1 and "CAN bus lost" in result.message
    assert len(result.message) < 200, result.message
    assert all(s in OFF for s in states.values()), states
    # nothing the master sent arrived: the drives' own consumers stopped them (master 127)
    assert all(ev and set(ev) == {127} for ev in events.values()), events
    assert len(result.recording.joinpath("steps.csv").read_text().splitlines()) >= 3


def test_a_stuck_guarding_toggle_stops_the_run_in_one_line_naming_the_drive(tmp_path):
    ctrl = Creep(3, lambda head: ctrl.drives["tilt"].stick_toggle())
    cfg = supervised_config("node_guarding", "csp")
    result, states, _ = run_with_drives(ctrl, tmp_path, cfg=cfg)
    assert result.reason == "stopped" and "\n" not in result.message, result
    assert "axis tilt (node 2): node guarding: two answers in a row with toggle" in result.message
    assert all(s is PowerState.SWITCH_ON_DISABLED for s in states.values()), states


def _kill_sync(head):
    def boom():
        raise RuntimeError("simulated crash of the SYNC thread")

    head._cycle.send_sync = boom


def test_a_dying_sync_thread_stops_the_run_and_every_drive(tmp_path):
    result, states, events = run_with_drives(Creep(3, _kill_sync), tmp_path)
    assert result.reason == "stopped"
    assert "cycle stopped: RuntimeError: simulated crash" in result.message
    assert all(s in OFF for s in states.values()), states


@pytest.mark.parametrize(
    "error",
    [ZeroDivisionError("float division by zero"), MemoryError(), OSError(28, "No space left")],
)
def test_any_exception_in_the_controller_ends_in_a_controlled_stop(tmp_path, error):
    def raise_it(head):
        raise error

    result, states, _ = run_with_drives(Creep(2, raise_it), tmp_path, steps=10)
    assert result.reason == "stopped" and type(error).__name__ in result.message
    assert all(s is PowerState.SWITCH_ON_DISABLED for s in states.values()), states


def _fail_on_call(n, error):
    calls = {"n": 0}

    def wrap(original):
        def inner(*args, **kwargs):
            calls["n"] += 1
            if calls["n"] == n:
                raise error
            return original(*args, **kwargs)

        return inner

    return wrap


@pytest.mark.parametrize(
    ("target", "error"),
    [
        ("fuzzytune.hardware.cameras.SimCameras.grab", RuntimeError("camera driver crashed")),
        ("fuzzytune.recordings.format.RecordingWriter.write_step", OSError(28, "No space left")),
        ("fuzzytune.hardware.guard.SafetyGuard.check_encoders", KeyError("left")),
    ],
    ids=["camera", "disk-full", "guard-bug"],
)
def test_exceptions_from_every_part_of_the_loop_stop_the_head(tmp_path, monkeypatch, target, error):
    import importlib

    module_name, cls_name, attr = target.rsplit(".", 2)
    cls = getattr(importlib.import_module(module_name), cls_name)
    monkeypatch.setattr(cls, attr, _fail_on_call(3, error)(getattr(cls, attr)))
    result, states, _ = run_with_drives(Creep(), tmp_path, steps=10)
    assert result.reason == "stopped" and type(error).__name__ in result.message
    assert "\n" not in result.message
    assert all(s is PowerState.SWITCH_ON_DISABLED for s in states.values()), states


def test_keyboard_interrupt_as_an_exception_still_disables_and_propagates(tmp_path):
    def interrupt(head):
        raise KeyboardInterrupt

    result, states, _ = run_with_drives(Creep(2, interrupt), tmp_path, steps=10)
    assert isinstance(result, KeyboardInterrupt)
    assert all(s is PowerState.SWITCH_ON_DISABLED for s in states.values()), states


def test_a_failing_halt_still_sends_the_disable(tmp_path):
    def break_halt(head):
        def fail():
            raise RuntimeError("halt lost")

        head._stop = fail
        raise RuntimeError("controller bug")

    result, states, _ = run_with_drives(Creep(2, break_halt), tmp_path, steps=10)
    assert "controller bug" in result.message and "stop failed: RuntimeError: halt lost" in (
        result.message
    )
    assert all(s is PowerState.SWITCH_ON_DISABLED for s in states.values()), states


def test_consumer_is_armed_at_bring_up_and_disarmed_on_a_clean_close():
    cfg = fast_config()
    with SimDrives.from_config(cfg) as drives:
        with CanopenHead(cfg) as head:
            head.enable()
            want = (127 << 16) | round(cfg.canopen.heartbeat_timeout_s * 1000)
            for d in drives.drives.values():
                raw = d.node.get_data(OD.HEARTBEAT_CONSUMER, 1)
                assert int.from_bytes(raw, "little") == want
                # monitoring from the first master heartbeat on (period 20 ms)
                wait_until(lambda d=d: d._consumed[127][1] is not None, what="monitoring")
        time.sleep(3 * cfg.canopen.heartbeat_timeout_s)
        assert all(d.consumer_events == [] for d in drives.drives.values())
        assert all(d.state is PowerState.SWITCH_ON_DISABLED for d in drives.drives.values())


def test_consumer_monitoring_starts_with_the_first_heartbeat():
    """Arming 0x1016 alone does not trip the consumer when the producer never spoke."""
    cfg = fast_config()
    with SimDrives.from_config(cfg) as drives:
        d = drives["left"]
        d.node.set_data(OD.HEARTBEAT_CONSUMER, 1, ((100 << 16) | 20).to_bytes(4, "little"))
        d._configure_consumer(1, (100 << 16) | 20)
        time.sleep(0.1)
        assert d.consumer_events == [] and d.state is PowerState.SWITCH_ON_DISABLED


# ----------------------------------------------------------------- SIGKILL (real subprocess)
def _udp_head_file(tmp_path, group, port, log_name):
    text = (ROOT / "heads" / "sim-head.toml").read_text()
    text = text.replace('interface = "virtual" ', 'interface = "udp_multicast" ')
    text = text.replace('channel = "fuzzytune-sim"', f'channel = "{group}"')
    text = text.replace("receive_own_messages = true ", "receive_own_messages = false ")
    text = text.replace("[canopen]", f"options = {{ port = {port} }}\n\n[canopen]", 1)
    text = text.replace("drives = true ", "drives = false ")
    # two processes on a loaded 2-core machine: generous (bounded) protocol timeouts
    text = text.replace("sdo_timeout_s = 0.3", "sdo_timeout_s = 1.0")
    text = text.replace("state_timeout_s = 0.5", "state_timeout_s = 1.5")
    text = text.replace("heartbeat_timeout_s = 0.2 ", "heartbeat_timeout_s = 0.4 ")
    # the drives answer from the (loaded) test process over UDP: late TPDOs are lost frames
    # and stale encoders to the master, which would stop the run before the kill; what is
    # tested is the kill (the drives' heartbeat consumers fire 0.4 s after it either way)
    for old, new in (
        ("max_lost_frames = 50", "max_lost_frames = 1000000"),
        ("watchdog_s = 0.5 ", "watchdog_s = 3.0 "),
    ):
        assert old in text, old
        text = text.replace(old, new)
    text = text.replace('eds = "drives/', f'eds = "{ROOT / "heads" / "drives"}/')
    path = tmp_path / "udp-head.toml"
    path.write_text(text)
    return path


def _group_and_port():
    rnd = random.Random(time.monotonic_ns())
    return f"239.74.{rnd.randrange(1, 255)}.{rnd.randrange(1, 255)}", rnd.randrange(20000, 60000)


@pytest.fixture(scope="module")
def multicast():
    """Skip (saying why) where the machine has no IPv4 multicast on loopback: the only bus
    python-can offers between processes without vcan or hardware."""
    group, port = _group_and_port()
    try:
        a = can.Bus(interface="udp_multicast", channel=group, port=port)
        b = can.Bus(interface="udp_multicast", channel=group, port=port)
    except Exception as err:  # noqa: BLE001 - no msgpack, no multicast socket
        pytest.skip(f"python-can udp_multicast unavailable here: {err}")
    try:
        a.send(can.Message(arbitration_id=0x7FF, data=b"\x01", is_extended_id=False))
        got = b.recv(2.0)
    finally:
        a.shutdown()
        b.shutdown()
    if got is None:
        pytest.skip("python-can udp_multicast: no multicast delivery on this machine")


@pytest.fixture(scope="module")
def creep_artifact(tmp_path_factory):
    return freeze_creeping(tmp_path_factory.mktemp("ctrl") / "creep.frozen.json")


@pytest.mark.skipif(os.name != "posix", reason="SIGKILL")
def test_sigkill_of_the_master_disables_every_drive_and_keeps_the_can_log(
    tmp_path, creep_artifact, multicast
):
    """The default log format (candump ``.log``) after a real kill; what a kill leaves of the
    other formats is checked in-process (test_what_a_kill_leaves_of_each_can_log_format)."""
    from fuzzytune.hardware.config import load_head_config

    suffix = ".log"
    group, port = _group_and_port()
    head_file = _udp_head_file(tmp_path, group, port, suffix)
    cfg = load_head_config(head_file)
    log_path = tmp_path / f"bus{suffix}"
    seen: list[can.Message] = []
    observer = can.Bus(interface="udp_multicast", channel=group, port=port)
    notifier = can.Notifier(observer, [seen.append], timeout=0.05)
    try:
        with SimDrives.from_config(
            cfg, start_deg={"left": 0.0, "right": 0.0}, interfaces=("udp_multicast",)
        ) as drives:
            cmd = [sys.executable, "-m", "fuzzytune", "run", "--controller", str(creep_artifact)]
            cmd += ["--head", str(head_file), "--sim", "plane", "--arm", "--steps", "100000"]
            cmd += ["--start-deg", "0", "--out", str(tmp_path / "run"), "--can-log", str(log_path)]
            env = {**os.environ, "PYTHONPATH": str(ROOT)}
            proc = subprocess.Popen(
                cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
            )
            try:
                wait_until(
                    lambda: (
                        all(d.state is PowerState.OPERATION_ENABLED for d in drives.drives.values())
                        or proc.poll() is not None
                    ),
                    timeout_s=60,
                    what="the master to enable the drives",
                )
                assert proc.poll() is None, proc.communicate()
                time.sleep(1.0)  # mid-run
                # what the kill must stop: the drives enabled at that moment (on a loaded
                # machine the master may already have stopped one by itself, e.g. on a late
                # loop: that is its own fail-safe, tested elsewhere, and not what is tested here)
                enabled = [
                    n for n, d in drives.drives.items() if d.state is PowerState.OPERATION_ENABLED
                ]
            finally:
                t_kill = time.time()
                proc.send_signal(signal.SIGKILL)
                stdout, stderr = proc.communicate()
            assert enabled, (
                f"the master stopped every drive before the kill: {stdout[-800:]} {stderr[-500:]}"
            )
            wait_until(
                lambda: all(d.state in OFF for d in drives.drives.values()),
                what="the drives' heartbeat consumers to disable them",
            )
            events = {n: set(drives.drives[n].consumer_events) for n in enabled}
            assert all(e == {127} for e in events.values()), (events, stderr[-500:])
            # the reaction bring-up wrote to 0x6007 (default 2), not the sim's default 0
            assert all(d.state is PowerState.SWITCH_ON_DISABLED for d in drives.drives.values())
    finally:
        notifier.stop()
        observer.shutdown()
    counts = {}
    for cob in (0x181, 0x182, 0x183, 0x184):
        # 0.5 s of slack: the master's bus thread may lag on a loaded machine; a frame it
        # never received before the kill was never written (that is not what is tested)
        counts[cob] = sum(1 for m in seen if m.arbitration_id == cob and m.timestamp < t_kill - 0.5)
    assert min(counts.values()) > 10, counts
    logged = list(can.LogReader(str(log_path)))  # reads to the end: no torn frame
    # Every drive TPDO the observer saw up to 0.5 s before the kill is in the master's log
    # (the master does not log its own frames: udp_multicast has no receive_own_messages).
    for cob, before in counts.items():
        in_log = sum(1 for m in logged if m.arbitration_id == cob)
        assert in_log >= before, (hex(cob), before, in_log)


def _on_disk(path):
    """The frames a reader finds in ``path`` now (while its writer is still open: what a
    SIGKILL leaves, since the process' buffers die with it and the file keeps what was
    written to the OS)."""
    try:
        return list(can.LogReader(str(path)))
    except Exception:  # noqa: BLE001 - an unfinished BLF may not even parse
        return []


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_what_a_kill_leaves_of_each_can_log_format(tmp_path, suffix):
    """``.log``/``.asc``: every frame is on disk as soon as it is logged (flushed per frame);
    ``.blf`` (documented): frames wait in a compressed container until it is full or the log
    is stopped, so a kill loses them. The real kill of a run: the SIGKILL test above."""
    from fuzzytune.hardware.canopen_head import KILL_SAFE_LOG_FORMATS, open_can_log

    path = tmp_path / f"bus{suffix}"
    listener, _ = open_can_log(path)
    sent = [
        can.Message(
            timestamp=1000.0 + i * 0.005,
            arbitration_id=0x181 + i % 4,
            data=bytes([i % 256, 0x37, 0, 0, 0x10, 0x27, 0, 0]),
            is_extended_id=False,
            channel="fuzzytune-sim",  # a string channel, as the virtual bus gives (BLF: a number)
        )
        for i in range(300)
    ]
    try:
        for i, msg in enumerate(sent, start=1):
            listener.on_message_received(msg)
            if suffix in KILL_SAFE_LOG_FORMATS and i in (1, 137):
                seen = _on_disk(path)  # no torn frame, nothing missing, mid-run
                assert [(m.arbitration_id, bytes(m.data)) for m in seen] == [
                    (m.arbitration_id, bytes(m.data)) for m in sent[:i]
                ]
        left = _on_disk(path)
        if suffix in KILL_SAFE_LOG_FORMATS:
            assert len(left) == len(sent)
        else:
            assert suffix == ".blf" and len(left) < len(sent)  # a kill now would lose them
    finally:
        listener.stop()
    assert len(_on_disk(path)) == len(sent)  # a clean stop writes everything, BLF too


@pytest.mark.parametrize("mode", ["pp", "csp"])
def test_a_target_that_does_not_fit_int32_stops_in_order(tmp_path, mode):
    """A config built in code skips the head file's range checks (counts_per_deg = 1e300):
    the target cannot be packed into 0x607A, and the run still ends with every drive off."""
    cfg = fast_config(canopen={"mode": mode})
    left = dataclasses.replace(cfg.axes["left"], counts_per_deg=1e300)
    cfg = dataclasses.replace(cfg, axes={**cfg.axes, "left": left})
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, drives=False))
    with SimDrives.from_config(cfg, start_deg={"left": 0.0, "right": 0.0}) as drives:
        result = run_head(
            Creep(),
            cfg,
            tmp_path / "out",
            scene="plane",
            arm=True,
            max_steps=5,
            start_theta_deg=0.0,
        )
        wait_until(lambda: all(d.state in OFF for d in drives.drives.values()))
    assert result.reason == "stopped" and "does not fit" in result.message, result
    assert "axis left (node 3)" in result.message
    assert "\n" not in result.message


# ----------------------------------------------------------------- the fail-safe, proven
def _i16(drive, index, sub=0):
    return int.from_bytes(drive.node.get_data(index, sub), "little", signed=True)


def _supervised(drive, supervision):
    """The drive watches the master now (its first heartbeat / guarding request arrived)."""
    if supervision == "node_guarding":
        return drive._guard_t is not None
    return drive._consumed.get(127, [0, None])[1] is not None


@pytest.mark.parametrize("mode", ["pp", "csp"])
@pytest.mark.parametrize("supervision", ["heartbeat", "node_guarding"])
def test_a_master_cut_off_mid_run_leaves_no_drive_enabled(supervision, mode):
    """Vendor-like dictionaries (0x6007 = 0; node guarding only: no 0x1016/0x1017): after the
    master's bus fails mid-move, every drive is off within 2 x the supervision timeout, by
    its own reaction — the one bring-up wrote."""
    cfg = supervised_config(supervision, mode)
    timeout_s = supervision_timeout_s(cfg)
    with SimDrives.from_config(cfg, start_deg={"left": 2.0, "right": 2.0}) as drives:
        assert all(_i16(d, OD.ABORT_CONNECTION) == 0 for d in drives.drives.values())
        head = CanopenHead(cfg)
        try:
            head.enable()
            assert all(_i16(d, OD.ABORT_CONNECTION) == 2 for d in drives.drives.values())
            wait_until(lambda: all(_supervised(d, supervision) for d in drives.drives.values()))
            head.command({"left": 6.0, "right": 6.0})
            wait_until(lambda: head.read_encoders().angles_deg["left"] > 2.5, what="moving")
            _bus_off(head)  # nothing the master sends arrives any more
            t_cut = time.monotonic()
            assert all(d.state is PowerState.OPERATION_ENABLED for d in drives.drives.values())
            time.sleep(max(0.0, t_cut + 2 * timeout_s - time.monotonic()))
            states = {n: d.state for n, d in drives.drives.items()}
            assert all(s is PowerState.SWITCH_ON_DISABLED for s in states.values()), states
            if supervision == "node_guarding":
                assert all(d.life_guard_events for d in drives.drives.values())
            else:
                assert all(d.consumer_events == [127] for d in drives.drives.values())
            with pytest.raises(HeadError, match="CAN bus lost") as info:
                wait_until(lambda: head.read_encoders() and False, what="the stop")
            assert "\n" not in str(info.value) and str(info.value).count("bus off") == 1
        finally:
            head.shutdown()


@pytest.mark.parametrize(
    ("supervision", "sync"),
    [("heartbeat", "thread"), ("node_guarding", "thread"), ("heartbeat", "periodic")],
)
def test_a_hung_control_loop_stops_the_drives(supervision, sync):
    """SYNC goes on (the cycle thread, or python-can's periodic task), but the loop stopped
    calling the driver: the master's heartbeat and guarding requests are withheld after
    2 x guard.watchdog_s, and the drives stop themselves."""
    cfg = supervised_config(supervision, "csp", guard={"watchdog_s": 0.1})
    timeout_s = supervision_timeout_s(cfg)
    with SimDrives.from_config(cfg) as drives:
        with CanopenHead(cfg, sync=sync) as head:
            head.enable()
            head.read_encoders()
            t_hang = time.monotonic()
            wait_until(
                lambda: all(d.state in OFF for d in drives.drives.values()),
                timeout_s=LOOP_SILENCE_WATCHDOGS * cfg.guard.watchdog_s + 2 * timeout_s + 1.0,
                what="the drives to stop themselves",
            )
            assert time.monotonic() - t_hang >= LOOP_SILENCE_WATCHDOGS * cfg.guard.watchdog_s
            assert head._cycle is not None and head._cycle.error is None  # the cycle lives
            with pytest.raises(HeadError):  # the drive's EMCY and NMT change follow its reaction
                wait_until(lambda: head.read_encoders() and False, what="the stop")


@pytest.mark.parametrize(
    ("option", "expected"),
    [(1, PowerState.FAULT), (2, PowerState.SWITCH_ON_DISABLED), (3, PowerState.SWITCH_ON_DISABLED)],
)
def test_a_silent_master_gets_the_configured_reaction(option, expected):
    """abort_connection_option (0x6007) 1 = fault, 2 = disable voltage, 3 = quick stop (then
    switch on disabled); written at bring-up over the drive's default 0."""
    cfg = fast_config()
    cfg = dataclasses.replace(
        cfg,
        axes={
            a: dataclasses.replace(x, abort_connection_option=option) for a, x in cfg.axes.items()
        },
    )
    with SimDrives.from_config(cfg) as drives:
        head = CanopenHead(cfg)
        head.enable()
        assert all(_i16(d, OD.ABORT_CONNECTION) == option for d in drives.drives.values())
        wait_until(lambda: all(_supervised(d, "heartbeat") for d in drives.drives.values()))
        t0 = time.monotonic()
        head._cycle.stopped.set()  # the master falls silent (no heartbeat, no SYNC)
        wait_until(lambda: all(d.state is expected for d in drives.drives.values()))
        # CiA 301: the loss is detected after the consumer time, not before
        assert time.monotonic() - t0 >= cfg.canopen.heartbeat_timeout_s - 0.05
        if option == 1:
            assert all(d._error_code == 0x8130 for d in drives.drives.values())
        head._cycle.error = RuntimeError("silenced by the test")
        head.shutdown()


def _read_only(drive):
    drive.node.object_dictionary[OD.ABORT_CONNECTION].access_type = "ro"  # SDO write aborted


def _keeps_zero(drive):  # takes the write, goes on reading 0 (a firmware that ignores it)
    drive.node.add_read_callback(
        lambda index, subindex, od: 0 if index == OD.ABORT_CONNECTION else None
    )


@pytest.mark.parametrize(
    ("quirk", "says"), [(_read_only, "cannot be set"), (_keeps_zero, "reads 0")]
)
def test_a_drive_that_cannot_take_the_reaction_is_refused_in_one_line(quirk, says):
    cfg = fast_config()
    with SimDrives.from_config(cfg) as drives:
        quirk(drives["tilt"])
        head = CanopenHead(cfg)
        with pytest.raises(HeadInitError) as info:
            head.open()
        text = str(info.value)
        assert "axis tilt (node 2)" in text and "0x6007" in text and "\n" not in text
        assert says in text and "would not stop itself" in text
        head.shutdown()
        assert all(d.state is PowerState.SWITCH_ON_DISABLED for d in drives.drives.values())
