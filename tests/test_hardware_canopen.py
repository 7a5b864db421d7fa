"""CiA 402 over CANopen against simulated drives on python-can's virtual bus; the guard."""

from __future__ import annotations

import struct
import time

import pytest
from _hardware_support import fast_config, leak_check, supervised_config

from fuzzytune.errors import HeadError, HeadFaultError, HeadTimeoutError, SafetyStop
from fuzzytune.hardware.canopen_head import CanopenHead, native_periodic, scan
from fuzzytune.hardware.cia402 import (
    OD,
    Command,
    PowerState,
    decode_command,
    decode_statusword,
    emcy_severity,
    emcy_text,
    interpolation_period,
)
from fuzzytune.hardware.guard import SafetyGuard
from fuzzytune.hardware.head import DryRunHead, Encoders, HeadHealth, HeadState, SimHead
from fuzzytune.hardware.sim_drive import SimDrives


@pytest.fixture(autouse=True)
def _no_leaks():
    yield from leak_check()


def wait_until(cond, timeout_s=1.0, what="condition"):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.002)
    raise AssertionError(f"timed out waiting for {what}")


# ----------------------------------------------------------------------------- tables
@pytest.mark.parametrize(
    ("statusword", "state"),
    [  # CiA 402-2 Table 33, with unrelated bits (remote 0x200, target reached 0x400) set
        (0x0000, PowerState.NOT_READY_TO_SWITCH_ON),
        (0x0250, PowerState.SWITCH_ON_DISABLED),
        (0x0231, PowerState.READY_TO_SWITCH_ON),
        (0x0233, PowerState.SWITCHED_ON),
        (0x0637, PowerState.OPERATION_ENABLED),
        (0x0217, PowerState.QUICK_STOP_ACTIVE),
        (0x021F, PowerState.FAULT_REACTION_ACTIVE),
        (0x0218, PowerState.FAULT),
    ],
)
def test_statusword_decoding(statusword, state):
    assert decode_statusword(statusword) is state


@pytest.mark.parametrize(
    ("controlword", "cmd"),
    [
        (0x06, Command.SHUTDOWN),
        (0x07, Command.SWITCH_ON),
        (0x0F, Command.ENABLE_OPERATION),
        (0x00, Command.DISABLE_VOLTAGE),
        (0x02, Command.QUICK_STOP),
        (0x3F, Command.ENABLE_OPERATION),
    ],
)
def test_controlword_decoding(controlword, cmd):
    assert decode_command(controlword) is cmd


def test_emcy_text_exact_class_and_register():
    assert emcy_text(0x2310) == "0x2310 continuous over-current"
    assert emcy_text(0x8131) == "0x8131 life guard error or heartbeat error"  # class 0x8130
    assert emcy_text(0x4AAA) == "0x4AAA temperature"  # generic class 0x4000
    assert "current" in emcy_text(0x2310, 0x03) and "generic" in emcy_text(0x2310, 0x03)


# ----------------------------------------------------------------------------- protocol
def _rig(mode, **canopen):
    cfg = fast_config(canopen={"mode": mode, "sync_period_s": 0.004, **canopen})
    with SimDrives.from_config(cfg, start_deg={"left": 3.0, "right": 3.0}) as drives:
        head = CanopenHead(cfg)
        try:
            yield cfg, drives, head
        finally:
            head.shutdown()


@pytest.fixture(params=["pp", "csp"])
def rig(request):
    """Drives and a head not opened yet, in each mode (for what differs between PP and CSP:
    enabling, commanding, moving)."""
    yield from _rig(request.param)


@pytest.fixture
def rig1():
    """:func:`rig` in one mode (CSP, the sim head's) for what does not depend on the mode:
    faults, EMCY, heartbeats, TPDO counting, the dry run, the power state machine."""
    yield from _rig("csp")


def test_bring_up_enable_move_and_shutdown(rig):
    cfg, drives, head = rig
    head.open()
    enc = head.read_encoders()
    assert enc.angles_deg["left"] == pytest.approx(3.0) and enc.theta_right_deg == pytest.approx(
        3.0
    )
    # the right axis is mounted mirrored: +3 deg inward is -3000 counts on the drive
    assert drives["right"].reported_position() == -3000
    head.enable()
    assert all(d.state is PowerState.OPERATION_ENABLED for d in drives.drives.values())
    assert drives["left"]._mode() == cfg.mode_code
    head.command({"left": 4.0, "right": 4.5})
    wait_until(lambda: abs(head.read_encoders().angles_deg["right"] - 4.5) < 0.002, what="move")
    assert head.read_encoders().angles_deg["left"] == pytest.approx(4.0, abs=0.002)
    assert head.read_encoders().angles_deg["pan"] == pytest.approx(0.0)
    head.shutdown()
    head.shutdown()  # idempotent
    assert head.state is HeadState.SHUT_DOWN
    assert all(d.state is PowerState.SWITCH_ON_DISABLED for d in drives.drives.values())
    with pytest.raises(HeadError, match="shut down|needs an open head"):
        head.read_encoders()


def test_target_set_to_actual_before_enabling():
    """A stale 0x607A must not be followed when a CSP drive is enabled."""
    cfg = fast_config(canopen={"mode": "csp", "sync_period_s": 0.004})
    with SimDrives.from_config(cfg, start_deg={"left": 3.0, "right": 3.0}) as drives:
        stale = struct.pack("<i", 15_000)  # 15 deg, e.g. left over from a previous run
        for d in drives.drives.values():
            d.node.data_store.setdefault(OD.TARGET_POSITION, {})[0] = stale
        with CanopenHead(cfg) as head:
            head.enable()
            time.sleep(0.05)
            assert head.read_encoders().angles_deg["left"] == pytest.approx(3.0, abs=1e-3)
        # negative control: the same drive enabled without that precaution does jump
        d = drives["left"]
        d.node.data_store[OD.TARGET_POSITION][0] = stale
        d.node.nmt.state = "OPERATIONAL"
        for cmd in (Command.SHUTDOWN, Command.SWITCH_ON, Command.ENABLE_OPERATION):
            d.node.set_data(OD.CONTROLWORD, 0, struct.pack("<H", cmd.controlword))
        time.sleep(0.05)
        d._advance()
        assert d.position > 14_000


def test_wrong_node_id_fails_bring_up_in_one_line():
    cfg = fast_config(canopen={"sdo_timeout_s": 0.05})
    with SimDrives({"only": 1}, channel=cfg.bus.channel):
        head = CanopenHead(cfg)
        with pytest.raises(HeadTimeoutError) as info:
            head.open()
        assert "node 2" in str(info.value) and "\n" not in str(info.value)
        head.shutdown()


def test_emcy_fault_is_reported_and_reset(rig1):
    cfg, drives, head = rig1
    head.enable()
    drives["tilt"].inject_fault(0x2310)
    with pytest.raises(HeadFaultError) as info:
        wait_until(lambda: head.read_encoders() and False, what="fault")
    assert info.value.code == 0x2310
    assert "axis tilt (node 2)" in str(info.value) and "over-current" in str(info.value)
    wait_until(lambda: any("over-current" in t for t in head.health().emcy), what="EMCY")
    head.reset_fault()
    assert drives["tilt"].state is PowerState.SWITCH_ON_DISABLED
    head.enable()
    assert head.state is HeadState.ENABLED
    head.read_encoders()


def test_enable_refuses_a_faulted_drive(rig1):
    cfg, drives, head = rig1
    head.open()
    drives["left"].inject_fault(0x7305)
    time.sleep(0.02)
    with pytest.raises(HeadFaultError, match="encoder"):
        head.enable()


def test_heartbeat_loss_times_out(rig1):
    cfg, drives, head = rig1
    head.enable()
    drives["pan"].stop_heartbeat()
    with pytest.raises(HeadTimeoutError, match=r"axis pan \(node 1\): heartbeat lost"):
        wait_until(lambda: head.read_encoders() and False, timeout_s=2.0, what="timeout")


def test_dropped_tpdos_are_counted(rig1):
    cfg, drives, head = rig1
    head.open()
    time.sleep(0.02)
    assert head.health().total_lost_frames == 0
    drives["left"].drop_tpdos(3)
    expected = {"pan": 0, "tilt": 0, "left": 3, "right": 0}
    # a frame late by more than a SYNC period counts until it arrives: wait for the steady value
    # (3 s: on a loaded machine frames come late for a while; the count settles when they stop)
    wait_until(
        lambda: head.health().lost_frames == expected,
        timeout_s=3.0,
        what=f"lost frames {expected}",
    )
    time.sleep(0.03)
    wait_until(
        lambda: head.health().lost_frames == expected, timeout_s=3.0, what="lost frames still exact"
    )


def test_scan_finds_the_four_drives():
    cfg = fast_config()
    with SimDrives.from_config(cfg):
        assert scan(cfg, wait_s=0.1) == [1, 2, 3, 4]


def test_dry_run_reads_but_never_enables(rig1):
    cfg, drives, head = rig1
    dry = DryRunHead(cfg, reader=head)
    with dry:
        dry.enable()
        dry.command({"left": 9.0, "right": 9.0})
        time.sleep(0.03)
        assert dry.read_encoders().angles_deg["left"] == pytest.approx(3.0)
        assert dry.commands[-1]["left"] == 9.0
    assert all(d.state is PowerState.SWITCH_ON_DISABLED for d in drives.drives.values())
    assert head.state is HeadState.SHUT_DOWN


def test_commands_need_an_enabled_head_and_finite_numbers():
    cfg = fast_config()
    head = SimHead(cfg, time_constant_s=0.0)
    with head:
        with pytest.raises(HeadError, match="needs an enabled head"):
            head.command({"left": 1.0})
        head.enable()
        with pytest.raises(HeadError, match="finite angle"):
            head.command({"left": float("nan")})
        with pytest.raises(HeadError, match="unknown axis"):
            head.command({"eye": 1.0})
        assert head.command({"left": 2.0})["right"] == 0.0
        assert head.read_encoders().angles_deg["left"] == 2.0


def test_sim_head_first_order_lag():
    t = [0.0]
    cfg = fast_config()
    head = SimHead(cfg, time_constant_s=0.1, clock=lambda: t[0])
    with head:
        head.enable()
        head.command({"left": 1.0})
        t[0] = 0.1
        assert head.read_encoders().angles_deg["left"] == pytest.approx(1 - 0.36787944, abs=1e-6)


# ----------------------------------------------------------------------------- guard
def _enc(t, **angles):
    base = dict.fromkeys(("pan", "tilt", "left", "right"), 0.0)
    base.update(angles)
    return Encoders(base, dict.fromkeys(base, t))


def test_guard_position_limits_and_no_divergence():
    cfg = fast_config(guard={"max_step_deg": float("inf")})
    g = SafetyGuard(cfg, clock=lambda: 0.0)
    out = g.limit({"left": -0.4, "right": 25.0, "pan": 95.0}, _enc(0.0))
    assert out.target_deg == {"left": 0.0, "right": 20.0, "pan": 90.0}
    assert out.clipped and any("below 0 deg" in r for r in out.reasons)


def test_guard_rate_and_step_limits():
    t = [0.0]
    cfg = fast_config(guard={"max_step_deg": 1.0})
    g = SafetyGuard(cfg, clock=lambda: t[0])
    head = SimHead(cfg, time_constant_s=0.0)
    with head:
        head.enable()
        assert g.command(head, {"left": 5.0}, _enc(0.0)).target_deg["left"] == 1.0
        t[0] = 0.001  # 1 ms later: 400 deg/s allows 0.4 deg
        assert g.command(head, {"left": 1.9}, _enc(0.001, left=1.0)).target_deg[
            "left"
        ] == pytest.approx(1.4)
        assert g.clipped_count == 2


def test_guard_refuses_a_real_head_unless_armed():
    cfg = fast_config()

    class Real(SimHead):
        backend = "canopen"

    with Real(cfg) as head:
        head.enable()
        with pytest.raises(SafetyStop, match="without arm=True"):
            SafetyGuard(cfg).command(head, {"left": 1.0}, _enc(time.monotonic()))
        SafetyGuard(cfg, arm=True).command(head, {"left": 1.0}, _enc(time.monotonic()))


def test_guard_watchdog_implausible_jump_stuck_and_lost():
    t = [10.0]
    cfg = fast_config()
    g = SafetyGuard(cfg, clock=lambda: t[0])
    g.check_encoders(_enc(10.0, left=1.0))
    t[0] = 10.0 + cfg.guard.watchdog_s + 0.01
    with pytest.raises(SafetyStop, match="watchdog: no fresh encoder frame"):
        g.check_encoders(_enc(10.0, left=1.0))
    t[0] = 11.0
    with pytest.raises(SafetyStop, match="implausible encoder right"):
        g.check_encoders(_enc(11.0, right=40.0))
    g = SafetyGuard(cfg, clock=lambda: t[0])
    g.check_encoders(_enc(11.0, pan=-40.0))
    with pytest.raises(SafetyStop, match="jump on pan"):
        g.check_encoders(_enc(11.001, pan=-40.0 + cfg.guard.max_encoder_jump_deg + 1))
    g = SafetyGuard(cfg, clock=lambda: t[0])
    g._last_target = {"left": 5.0}
    with pytest.raises(SafetyStop, match="stuck encoder on left"):
        for i in range(cfg.guard.stuck_reads + 1):
            g.check_encoders(_enc(11.0 + i * 0.001, left=1.0))
    g = SafetyGuard(cfg, clock=lambda: t[0])
    with pytest.raises(SafetyStop, match="frames lost"):
        g.check_encoders(
            _enc(11.0), HeadHealth(lost_frames={"left": cfg.guard.max_lost_frames + 1})
        )
    g.note_image(10.0)
    g.check_image(10.0 - cfg.guard.watchdog_s / 2)
    with pytest.raises(SafetyStop, match="image pair took"):
        g.check_image(10.0 - cfg.guard.watchdog_s - 0.01)
    with pytest.raises(SafetyStop, match="no image"):
        g.check_image(10.5)


def test_injected_network_is_left_as_found():
    import can
    import canopen

    cfg = fast_config()
    with SimDrives.from_config(cfg):
        bus = can.Bus(interface="virtual", channel=cfg.bus.channel, receive_own_messages=True)
        net = canopen.Network(bus)
        net.NOTIFIER_CYCLE = 0.05
        net.connect()
        before = {k: list(v) for k, v in net.subscribers.items()}
        try:
            with CanopenHead(cfg, network=net) as head:
                head.enable()
                head.command({"tilt": 1.0})
                wait_until(lambda: abs(head.read_encoders().angles_deg["tilt"] - 1.0) < 0.002)
            assert net.bus is bus and len(net) == 0
            assert {k: list(v) for k, v in net.subscribers.items() if v} == before
        finally:
            net.disconnect()


def _cw(drive, value):
    drive.node.set_data(OD.CONTROLWORD, 0, struct.pack("<H", value))
    return drive.state


def test_sim_drive_follows_the_cia402_transition_table():
    """CiA 402-2 Table 30, transition by transition (numbers in the comments)."""
    from fuzzytune.hardware.sim_drive import SimDrive

    d = SimDrive(5, time_constant_s=0.0)
    s = PowerState
    assert d.state is s.SWITCH_ON_DISABLED
    assert _cw(d, 0x07) is s.SWITCH_ON_DISABLED  # switch on is not allowed from here
    assert _cw(d, 0x06) is s.READY_TO_SWITCH_ON  # 2
    assert _cw(d, 0x07) is s.SWITCHED_ON  # 3
    assert _cw(d, 0x0F) is s.OPERATION_ENABLED  # 4
    assert _cw(d, 0x07) is s.SWITCHED_ON  # 5
    assert _cw(d, 0x06) is s.READY_TO_SWITCH_ON  # 6
    assert _cw(d, 0x00) is s.SWITCH_ON_DISABLED  # 7
    for cw in (0x06, 0x07, 0x0F):
        _cw(d, cw)
    assert _cw(d, 0x06) is s.READY_TO_SWITCH_ON  # 8
    for cw in (0x07, 0x0F):
        _cw(d, cw)
    assert _cw(d, 0x02) is s.QUICK_STOP_ACTIVE  # 11
    assert _cw(d, 0x0F) is s.OPERATION_ENABLED  # 16
    assert _cw(d, 0x00) is s.SWITCH_ON_DISABLED  # 9
    d.state = s.FAULT  # (inject_fault would also send an EMCY, which needs a bus)
    assert _cw(d, 0x0F) is s.FAULT  # nothing but a fault reset leaves FAULT
    assert _cw(d, 0x80) is s.SWITCH_ON_DISABLED  # 15 (rising edge of bit 7)
    assert d.statusword & 0x6F == 0x40


@pytest.fixture
def rig_short_state_timeout():
    """:func:`rig1` whose power-state transitions time out after 0.1 s (the sim drive changes
    state within the SDO write; a stalled reader still sees the change after the deadline)."""
    yield from _rig("csp", state_timeout_s=0.1)


def test_enable_timeout_names_the_last_state(rig_short_state_timeout):
    cfg, drives, head = rig_short_state_timeout
    drives["right"].refuse_power()
    with pytest.raises(HeadTimeoutError) as info:
        head.enable()
    msg = str(info.value)
    assert msg.startswith("axis right (node 4): still READY_TO_SWITCH_ON (statusword 0x")
    assert "after SWITCH_ON (controlword 0x0007)" in msg


def test_csp_setpoints_are_rate_limited_per_sync(tmp_path):
    """CSP: a 2 deg command reaches the drive as a ramp of <= max_rate x SYNC period steps."""
    import dataclasses

    import can

    cfg = fast_config(canopen={"mode": "csp", "sync_period_s": 0.004})
    left = dataclasses.replace(cfg.axes["left"], max_rate_deg_s=100.0)
    cfg = dataclasses.replace(cfg, axes={**cfg.axes, "left": left})
    with SimDrives.from_config(cfg, start_deg={"left": 3.0, "right": 3.0}):
        with CanopenHead(cfg, can_log=tmp_path / "csp.log") as head:
            head.enable()
            head.command({"left": 5.0})
            wait_until(
                lambda: abs(head.read_encoders().angles_deg["left"] - 5.0) < 0.002,
                what="the ramp to end",
            )
    targets = [
        struct.unpack("<Hi", bytes(m.data))[1]
        for m in can.LogReader(str(tmp_path / "csp.log"))
        if m.arbitration_id == 0x203 and bytes(m.data[:2]) == b"\x0f\x00"  # while enabled
    ]
    steps = [b - a for a, b in zip(targets, targets[1:])]
    per_sync = 100.0 * 1000.0 * 0.004  # deg/s x counts/deg x s = 400 counts
    assert max(steps) <= per_sync + 1 and min(steps) >= 0
    assert targets[-1] == 5000 and sum(1 for d in steps if d > 0) >= 5  # a ramp, not a jump


def test_a_fault_blocks_commands_until_reset(rig):
    cfg, drives, head = rig
    head.enable()
    drives["left"].inject_fault(0x7305)
    with pytest.raises(HeadFaultError):
        wait_until(lambda: head.read_encoders() and False, what="fault")
    assert head.state is HeadState.FAULT
    with pytest.raises(HeadError, match="needs an enabled head, state is fault"):
        head.command({"left": 4.0})
    head.reset_fault()
    head.enable()
    head.command({"left": 4.0})
    wait_until(lambda: abs(head.read_encoders().angles_deg["left"] - 4.0) < 0.002, what="move")


@pytest.mark.parametrize("suffix", [".log", ".blf", ".asc"])
def test_can_log_formats_read_back(tmp_path, suffix):
    import can

    cfg = fast_config()
    path = tmp_path / f"traffic{suffix}"
    with SimDrives.from_config(cfg):
        with CanopenHead(cfg, can_log=path) as head:
            head.enable()
            head.command({"left": 1.0})
            time.sleep(0.03)
    ids = {m.arbitration_id for m in can.LogReader(str(path))}
    # NMT, SYNC, TPDO1/RPDO1 of node 3, its SDO both ways, its heartbeat, the master's (0x77F)
    assert {0x000, 0x080, 0x183, 0x203, 0x603, 0x583, 0x703, 0x77F} <= ids


def test_pp_moves_at_the_profile_velocity():
    cfg = fast_config(canopen={"mode": "pp", "profile_velocity_deg_s": 50.0})
    with SimDrives.from_config(cfg) as drives:
        with CanopenHead(cfg) as head:
            head.enable()
            t0 = time.monotonic()
            head.command({"pan": 2.0})
            wait_until(
                lambda: abs(head.read_encoders().angles_deg["pan"] - 2.0) < 0.002, what="the move"
            )
            took = time.monotonic() - t0
            assert drives["pan"]._read_u(OD.PROFILE_VELOCITY, 0) == 50_000  # counts/s
    assert took >= 2.0 / 50.0 * 0.9  # 2 deg at 50 deg/s: at least 40 ms


def test_pp_profile_velocity_is_capped_at_the_axis_rate_limit():
    """A first PP command has no time base for the guard's rate limit: the drive's profile
    velocity (0x6081) is the axis' max_rate_deg_s when the configured one is faster."""
    cfg = fast_config(canopen={"mode": "pp", "profile_velocity_deg_s": 500.0})
    rates = {a: cfg.axes[a].max_rate_deg_s for a in ("pan", "tilt", "left", "right")}
    assert all(r < 500.0 for r in rates.values())
    with SimDrives.from_config(cfg) as drives:
        with CanopenHead(cfg) as head:
            head.enable()
            for axis, rate in rates.items():
                cpd = cfg.axes[axis].counts_per_deg
                assert drives[axis]._read_u(OD.PROFILE_VELOCITY, 0) == round(rate * cpd)


def test_a_failing_can_log_never_raises_into_the_bus_thread(tmp_path, caplog):
    import can

    from fuzzytune.hardware.canopen_head import _SafeLog, open_can_log

    class Broken(can.Listener):
        def on_message_received(self, msg):
            raise RuntimeError("disk full")

    safe = _SafeLog(Broken(), tmp_path / "x.log")
    safe.on_message_received(can.Message(arbitration_id=0x80))
    safe.on_message_received(can.Message(arbitration_id=0x80))
    assert safe.failed and caplog.text.count("CAN log stopped: disk full") == 1
    with pytest.raises(HeadError, match=r"traffic.xyz: CAN log: expected a .log, .asc, .blf"):
        open_can_log(tmp_path / "traffic.xyz")
    (tmp_path / "old.log").write_text("keep me")
    with pytest.raises(HeadError, match=r"old.log: CAN log: exists"):
        open_can_log(tmp_path / "old.log")
    assert (tmp_path / "old.log").read_text() == "keep me"


# ----------------------------------------------------------------------------- faults
@pytest.fixture
def running():
    cfg = fast_config(canopen={"sync_period_s": 0.004})
    with SimDrives.from_config(cfg, start_deg={"left": 3.0, "right": 3.0}) as drives:
        head = CanopenHead(cfg)
        try:
            head.enable()
            yield cfg, drives, head
        finally:
            head.shutdown()


def _stop_reason(head, timeout_s=1.0):
    with pytest.raises(HeadError) as info:
        wait_until(lambda: head.read_encoders() and False, timeout_s=timeout_s, what="a stop")
    return info.value


def test_emcy_severity_follows_cia301():
    assert [emcy_severity(c) for c in (0x0000, 0x8110, 0x8120, 0x8140)] == [
        "reset",
        "warning",
        "warning",
        "warning",
    ]
    assert {emcy_severity(c) for c in (0x2310, 0x8130, 0x4210, 0x8611, 0xFF01)} == {"error"}


def test_a_warning_emcy_and_its_reset_do_not_stop_a_run(running):
    cfg, drives, head = running
    drives["left"].send_emcy(0x8120)  # CAN error passive: the drive works on
    wait_until(lambda: head.health().warnings.get("left"), what="the warning")
    assert "error passive" in head.health().warnings["left"][0]
    head.command({"left": 3.5})
    wait_until(lambda: abs(head.read_encoders().angles_deg["left"] - 3.5) < 0.002, what="move")
    drives["left"].send_emcy(0)  # error reset
    wait_until(lambda: not head.health().warnings, what="the reset")
    head.read_encoders()
    assert head.state is HeadState.ENABLED


def test_an_error_emcy_stops_naming_the_drive_and_the_code(running):
    cfg, drives, head = running
    drives["pan"].send_emcy(0x4210, 0x09)  # reported, no state change (yet)
    err = _stop_reason(head)
    assert isinstance(err, HeadFaultError) and err.code == 0x4210
    assert "axis pan (node 1)" in str(err) and "excess temperature" in str(err)


def test_a_drive_reset_stops_the_run_with_its_own_line(running):
    cfg, drives, head = running
    drives["right"].reset_node()
    err = _stop_reason(head)
    assert not isinstance(err, HeadTimeoutError)  # the heartbeat said so: no timeout needed
    assert str(err).startswith("axis right (node 4): boot-up: the drive was reset")


def test_a_lost_receive_thread_is_one_short_line_and_no_traceback(running, capfd, monkeypatch):
    import threading

    import can

    cfg, drives, head = running
    died = []
    monkeypatch.setattr(threading, "excepthook", died.append)

    def unplugged(timeout):
        raise can.CanOperationError("receive failed (simulated: adapter unplugged)")

    head.network.bus._recv_internal = unplugged
    err = _stop_reason(head)
    text = str(err)
    assert "CAN bus lost" in text and text.count("adapter unplugged") == 1
    assert "\n" not in text and len(text) < 200, text
    with pytest.raises(HeadError) as again:  # the same single cause, not one per axis
        head.stop()
    assert str(again.value) == text
    head.shutdown()
    assert died == [] and "Traceback" not in capfd.readouterr().err


# ----------------------------------------------------------------------------- SYNC, timing
def test_interpolation_period_is_mantissa_times_ten_to_the_index():
    for period_s in (0.001, 0.004, 0.005, 0.0025, 0.01, 0.02, 0.1, 0.25):
        mantissa, index = interpolation_period(period_s)
        assert 1 <= mantissa <= 255 and -6 <= index <= 0
        assert mantissa * 10.0**index == pytest.approx(period_s, rel=1e-9)
    with pytest.raises(ValueError):
        interpolation_period(1e-7)


def test_periodic_sync_and_the_cycle_timing_objects():
    """SYNC from python-can's send_periodic (its thread here; the kernel's on socketcan); the
    bring-up wrote 0x1006, 0x60C2 and 0x1029:01 and read them back."""
    cfg = fast_config(canopen={"mode": "csp", "sync_period_s": 0.004, "sync": "periodic"})
    with SimDrives.from_config(cfg, start_deg={"left": 3.0, "right": 3.0}) as drives:
        with CanopenHead(cfg) as head:  # canopen.sync of the head file
            assert head.sync_source == "periodic" and head._cycle.send_sync is None
            assert not native_periodic(head.network.bus)  # virtual: "auto" keeps the thread
            head.enable()
            head.command({"left": 4.0})
            wait_until(
                lambda: abs(head.read_encoders().angles_deg["left"] - 4.0) < 0.002, what="move"
            )
            d = drives["left"]
            assert int.from_bytes(d.node.get_data(OD.COMM_CYCLE_PERIOD, 0), "little") == 4000
            got = (d.node.get_data(OD.INTERPOLATION_PERIOD, 1)[0], d._value(0x60C2, 2, "<b", 0))
            assert got == interpolation_period(0.004) == (40, -4)
            assert d.node.get_data(OD.ERROR_BEHAVIOUR, 1) == b"\x00"
            # counted against the SYNC periods elapsed: a few late frames, not one per period
            # (on a loaded machine python-can's SYNC thread falls behind and catches up)
            periods = (time.monotonic() - head._sync_t0) / cfg.canopen.sync_period_s
            lost = head.health().total_lost_frames
            assert lost < max(20, 0.1 * len(drives.drives) * periods), (lost, periods)


# ----------------------------------------------------------------------------- node guarding
@pytest.fixture
def guarded():
    """A running head whose drives supervise it by node guarding (no 0x1016/0x1017)."""
    cfg = supervised_config("node_guarding", "pp", canopen={"sync_period_s": 0.004})
    with SimDrives.from_config(cfg, start_deg={"left": 3.0, "right": 3.0}) as drives:
        head = CanopenHead(cfg)
        try:
            head.enable()
            yield cfg, drives, head
        finally:
            head.shutdown()


def _answers(drive, n):
    """Wait until the drive has answered ``n`` more guarding requests."""
    start = drive.guard_requests
    wait_until(lambda: drive.guard_requests >= start + n, timeout_s=3.0, what="guarding answers")


def test_guarding_answers_toggle_and_a_stuck_toggle_stops_naming_the_drive(guarded):
    cfg, drives, head = guarded
    _answers(drives["left"], 3)  # alternating answers: no error
    head.read_encoders()
    assert all(ax.guard_error is None and ax.toggle in (0, 1) for ax in head._axes.values())
    drives["left"].stick_toggle()
    err = _stop_reason(head, timeout_s=3.0)
    text = str(err)
    assert text.startswith("axis left (node 3): node guarding: two answers in a row with toggle")
    assert "reset or the answer is stale" in text and "\n" not in text
    head.shutdown()
    assert all(d.state is PowerState.SWITCH_ON_DISABLED for d in drives.drives.values())


def test_a_reset_seen_only_by_the_guarding_toggle_stops_the_run(guarded):
    """A drive that resets, loses its boot-up message and starts itself into OPERATIONAL
    (NMT auto-start): its NMT state looks right, only the toggle (back at 0) shows it."""
    cfg, drives, head = guarded
    d = drives["right"]
    deadline = time.monotonic() + 3.0
    while True:  # reset right after an answer with toggle 0: the next one repeats it
        with d._lock:
            if d._toggle == 1:
                d.reset_node(boot_up=False, auto_start=True)
                break
        assert time.monotonic() < deadline, "no guarding answer with toggle 0"
        time.sleep(0.002)
    assert d.node.nmt.state == "OPERATIONAL"
    err = _stop_reason(head, timeout_s=3.0)
    assert str(err).startswith("axis right (node 4): node guarding: two answers in a row")
    assert head._axes["right"].nmt_change is None  # nothing but the toggle said so
