"""Drives the way they come: EDS/DCF per axis, identity 0x1018, PDO mapping from the head file.

- the bundled EDS is what the simulated drives export today, and canopen's reader gives back
  the simulated dictionary entry by entry (an independent reader of our writer's output);
- broken or mismatching EDS files (not INI, not UTF-8, a missing entry, a wrong data type,
  an unmappable PDO entry, too many bits, a wrong suffix) are one line naming file and entry;
- the identity on the bus is compared with the head file (exact) or the EDS (vendor,
  product, major revision) and a mismatch refuses bring-up in one line;
- a non-default PDO mapping is written by SDO, read back, and the loop runs on it (PP and
  CSP); a drive with fixed PDOs missing an object is refused; canopen's own CiA 402 tables
  (``BaseNode402``'s ``State402``) agree with ours.
"""

from __future__ import annotations

import dataclasses
import time

import pytest
from _hardware_support import ROOT, SIM_HEAD, fast_config, leak_check

from fuzzytune.errors import HeadError, HeadInitError
from fuzzytune.hardware.canopen_head import CanopenHead
from fuzzytune.hardware.cia402 import ENABLE_PATH, OD, PowerState, decode_statusword
from fuzzytune.hardware.config import loads_head_config
from fuzzytune.hardware.eds import check_od, load_od
from fuzzytune.hardware.sim_drive import SIM_EDS_NAME, SimDrives, build_cia402_od, write_sim_eds

EDS = ROOT / "heads" / "drives" / SIM_EDS_NAME
DEFAULT_MAP = {"rpdo": {1: ((0x6040, 0), (0x607A, 0))}, "tpdo": {1: ((0x6041, 0), (0x6064, 0))}}


@pytest.fixture(autouse=True)
def _no_leaks():
    yield from leak_check()


def wait_until(cond, timeout_s=1.5, what="condition"):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.002)
    raise AssertionError(f"timed out waiting for {what}")


def _flat(od):
    out = {}
    for index in od:
        obj = od[index]
        members = obj.subindices.values() if hasattr(obj, "subindices") else [obj]
        for v in members:
            out[(v.index, v.subindex)] = (
                v.name,
                v.data_type,
                v.access_type,
                v.default,
                bool(v.pdo_mappable),
            )
    return out


# ----------------------------------------------------------------------------- the bundled EDS
def test_bundled_eds_is_what_the_simulated_drives_export():
    assert EDS.read_text(encoding="ascii") == write_sim_eds(), (
        "heads/drives EDS is stale: regenerate with fuzzytune.hardware.sim_drive.write_sim_eds"
    )


@pytest.mark.parametrize("node_id", [1, 4, 127])
def test_canopen_reads_the_exported_eds_back_entry_by_entry(node_id):
    od = load_od(EDS, node_id)
    assert _flat(od) == _flat(build_cia402_od(node_id))  # $NODEID resolved per node
    assert od[0x1401][1].default == 0x80000300 + node_id  # RPDO2 predefined, disabled
    info = od.device_information
    assert (info.vendor_number, info.product_number, info.revision_number) == (0, 0x402, 0x10000)


def test_the_bundled_sim_head_uses_the_eds():
    from fuzzytune.hardware.config import load_head_config

    cfg = load_head_config(SIM_HEAD)
    assert all(a.eds == EDS for a in cfg.axes.values())


# ----------------------------------------------------------------------------- broken EDS
def _edit(tmp_path, replace=None, drop_section=None, name="drive.eds", data=None):
    path = tmp_path / name
    if data is not None:
        path.write_bytes(data)
        return path
    text = EDS.read_text()
    for section in [drop_section] if isinstance(drop_section, str) else drop_section or ():
        if f"[{section}]" in text:
            text = _without(text, section)
    for old, new in replace or ():
        assert old in text, old
        text = text.replace(old, new, 1)
    path.write_text(text)
    return path


def _section_value(section, key, new):
    text = EDS.read_text()
    start = text.index(f"[{section}]")
    line_start = text.index(f"{key}=", start)
    line_end = text.index("\n", line_start)
    return (text[start:line_end], text[start:line_start] + f"{key}={new}")


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (lambda t: _edit(t, data=b"garbage with no section\n"), "not an EDS/DCF"),
        (lambda t: _edit(t, data=b"[1000]\x00\x01\n"), "NUL byte at byte 6"),
        (lambda t: _edit(t, data=b"[1000]\nParameterName=\xff\xfe\n"), "invalid UTF-8 at byte"),
        (lambda t: _edit(t, data="\ufeff".encode("utf-16")), "UTF-16"),
        (lambda t: _edit(t, name="drive.txt"), "expected a .eds or .dcf file"),
        (lambda t: _edit(t, data=b"[FileInfo]\nEdsVersion=4.0\n"), "no object dictionary"),
        (lambda t: _edit(t, drop_section="6064"), "entry 0x6064 position_actual: missing"),
        (
            lambda t: _edit(t, replace=[_section_value("6041", "DataType", "0x0007")]),
            "entry 0x6041 statusword: data type 0x0007 (UNSIGNED32), expected UNSIGNED16",
        ),
        (
            lambda t: _edit(t, replace=[_section_value("6064", "PDOMapping", "0")]),
            "entry 0x6064 position_actual: not PDO-mappable",
        ),
        (
            lambda t: _edit(t, drop_section=["1016sub1", "100C"]),
            "supervision: neither heartbeat (0x1016:01 missing) nor node guarding (0x100C missing)",
        ),
        (lambda t: _edit(t, drop_section="1A00"), "0x1A00"),
        (
            lambda t: _edit(t, replace=[_section_value("6064", "DataType", "zz")]),
            "cannot read an entry",
        ),
    ],
    ids=[
        "garbage",
        "binary",
        "latin1",
        "utf16",
        "suffix",
        "empty",
        "missing",
        "datatype",
        "unmappable",
        "no-consumer",
        "no-tpdo-map",
        "bad-number",
    ],
)
def test_a_broken_eds_is_one_line_naming_file_and_entry(tmp_path, make, expected):
    path = make(tmp_path)
    with pytest.raises(HeadError) as err:
        od = load_od(path, 3)
        check_od(od, str(path), mode="pp", **DEFAULT_MAP)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and expected in msg, msg


def test_a_pdo_over_64_bits_is_refused():
    od = build_cia402_od(3)
    objs = ((0x6064, 0), (0x607A, 0), (0x6041, 0))  # 80 bits
    with pytest.raises(HeadInitError, match="TPDO1: 80 bits mapped; a PDO carries at most 64"):
        check_od(od, "x.eds", mode="csp", rpdo=DEFAULT_MAP["rpdo"], tpdo={1: objs})


def test_a_huge_eds_is_refused_before_parsing(tmp_path, monkeypatch):
    import fuzzytune.hardware.eds as eds

    monkeypatch.setattr(eds, "MAX_EDS_BYTES", 1000)
    with pytest.raises(HeadError, match="drive.eds: EDS file") as err:
        load_od(_edit(tmp_path), 3)
    assert "\n" not in str(err.value)


def test_bring_up_names_the_axis_eds_that_is_broken(tmp_path):
    bad = _edit(tmp_path, replace=[_section_value("6041", "DataType", "0x0007")])
    cfg = fast_config()
    axes = dict(cfg.axes, left=dataclasses.replace(cfg.axes["left"], eds=bad))
    cfg = dataclasses.replace(cfg, axes=axes)
    with SimDrives.from_config(cfg):
        head = CanopenHead(cfg)
        with pytest.raises(HeadInitError, match=rf"{bad}: entry 0x6041 statusword"):
            head.open()
        head.shutdown()


def test_eds_path_in_the_head_file_is_relative_to_it_and_must_exist(tmp_path):
    text = SIM_HEAD.read_text().replace(
        'eds = "drives/fuzzytune-sim-cia402.eds"', 'eds = "drives/nope.eds"', 1
    )
    with pytest.raises(HeadError) as err:
        loads_head_config(text, source=str(SIM_HEAD))
    msg = str(err.value)
    assert "sim-head.toml:" in msg and "axes.pan.eds: expected an EDS/DCF file" in msg
    assert "nope.eds" in msg


# ----------------------------------------------------------------------------- identity
def _with_axis(cfg, axis, **changes):
    axes = dict(cfg.axes)
    axes[axis] = dataclasses.replace(axes[axis], **changes)
    return dataclasses.replace(cfg, axes=axes)


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"vendor_id": 0x9A}, "vendor-ID 0x00000000 on the bus, 0x0000009A expected (the head"),
        ({"serial": 7}, "serial number 0x00000003 on the bus, 0x00000007 expected"),
        (
            {"revision": 0x00010001, "revision_match": "exact"},
            "revision 0x00010000 on the bus, 0x00010001 expected",
        ),
        ({"revision": 0x00020000}, "revision 0x00010000 on the bus, major 0x0002 expected"),
    ],
)
def test_identity_mismatch_with_the_head_file_refuses_bring_up(changes, expected):
    cfg = _with_axis(fast_config(), "left", **changes)
    with SimDrives.from_config(cfg) as drives:
        head = CanopenHead(cfg)
        with pytest.raises(HeadInitError) as err:
            head.open()
        head.shutdown()
        assert all(d.state is PowerState.SWITCH_ON_DISABLED for d in drives.drives.values())
    msg = str(err.value)
    assert msg.startswith("axis left (node 3): identity 0x1018 does not match") and expected in msg


def test_identity_from_the_eds_product_and_major_revision(tmp_path):
    other = _edit(tmp_path, replace=[("ProductNumber=1026", "ProductNumber=1027")])
    cfg = _with_axis(fast_config(), "right", eds=other)
    with SimDrives.from_config(cfg):
        head = CanopenHead(cfg)
        with pytest.raises(HeadInitError, match=r"product code 0x00000402 on the bus, 0x00000403"):
            head.open()
        head.shutdown()
    minor = _edit(
        tmp_path, replace=[("RevisionNumber=65536", "RevisionNumber=65539")], name="m.eds"
    )
    major = _edit(
        tmp_path, replace=[("RevisionNumber=65536", "RevisionNumber=131072")], name="M.eds"
    )
    cfg = _with_axis(fast_config(), "right", eds=minor)
    with SimDrives.from_config(cfg), CanopenHead(cfg) as head:  # a newer minor revision is fine
        assert head.info()["axes"]["right"]["identity"]["revision"] == "0x00010000"
    cfg = _with_axis(fast_config(), "right", eds=major)
    with SimDrives.from_config(cfg):
        head = CanopenHead(cfg)
        with pytest.raises(HeadInitError, match="revision 0x00010000 on the bus, major 0x0002"):
            head.open()
        head.shutdown()


# ----------------------------------------------------------------------------- PDO mapping
PDO_TOML = """
[canopen.pdo]
rpdo1 = ["target_position"]
rpdo2 = ["modes_of_operation", "controlword"]
tpdo1 = ["statusword", "error_code", "modes_display"]
tpdo3 = ["0x6064"]
"""


def _mapped_config(mode):
    text = SIM_HEAD.read_text().replace("[guard]", PDO_TOML + "\n[guard]", 1)
    text = text.replace('mode = "csp"', f'mode = "{mode}"')
    cfg = loads_head_config(text, source=str(SIM_HEAD))
    fresh = fast_config()
    return dataclasses.replace(cfg, bus=fresh.bus, guard=fresh.guard, loop=fresh.loop)


@pytest.mark.parametrize("mode", ["pp", "csp"])
def test_a_non_default_pdo_mapping_is_written_read_back_and_driven(mode):
    import can

    cfg = _mapped_config(mode)
    assert cfg.canopen.tpdo == {1: ((0x6041, 0), (0x603F, 0), (0x6061, 0)), 3: ((0x6064, 0),)}
    seen: list[can.Message] = []
    observer = can.Bus(interface="virtual", channel=cfg.bus.channel)
    notifier = can.Notifier(observer, [seen.append], timeout=0.05)
    try:
        with SimDrives.from_config(cfg) as drives, CanopenHead(cfg) as head:
            info = head.info()["axes"]["left"]
            assert info["rpdo"] == {
                "0x203": ["0x607A target_position"],
                "0x303": ["0x6060 modes_of_operation", "0x6040 controlword"],
            }
            assert info["tpdo"] == {
                "0x183": ["0x6041 statusword", "0x603F error_code", "0x6061 modes_display"],
                "0x383": ["0x6064 position_actual"],
            }
            d = drives["left"]  # the drive holds what was written (its own decoding)
            assert sorted(d._rpdo) == [0x203, 0x303]
            assert [(cob, [e[0] for e in ent]) for cob, _, ent in d._tpdo] == [
                (0x183, [0x6041, 0x603F, 0x6061]),
                (0x383, [0x6064]),
            ]
            head.enable()
            head.command({"left": 3.0, "right": 3.0})
            wait_until(lambda: abs(head.read_encoders().angles_deg["left"] - 3.0) < 0.01)
            assert drives["right"].state is PowerState.OPERATION_ENABLED
    finally:
        notifier.stop()
        observer.shutdown()
    states = [d.state for d in drives.drives.values()]
    assert all(s is PowerState.SWITCH_ON_DISABLED for s in states)
    sizes = {m.arbitration_id: m.dlc for m in seen}
    assert sizes[0x183] == 5 and sizes[0x383] == 4 and sizes[0x303] == 3 and sizes[0x203] == 4
    assert 0x283 not in sizes and 0x483 not in sizes  # unused channels stay quiet
    # the modes-of-operation byte of RPDO2 carries the configured mode, never a stale one
    mode_code = 1 if mode == "pp" else 8
    assert {m.data[0] for m in seen if m.arbitration_id == 0x303} == {mode_code}


def test_the_loop_runs_on_a_non_default_mapping(tmp_path):
    from fuzzytune.hardware.loop import run_head

    class Verge:
        input_names = ("zncc", "depth")

        def step(self, **inputs):
            return -0.5

    result = run_head(
        Verge(),
        _mapped_config("pp"),
        tmp_path / "out",
        scene="plane",
        arm=True,
        max_steps=4,
        start_theta_deg=2.0,
    )
    assert result.reason == "max_steps"
    # 4 x 0.5 deg from 2 deg; each step starts from the encoders once they are within the
    # settle tolerance (0.02 deg) of the target, so up to 4 x 0.02 short of 4 deg
    assert 4.0 - 4 * 0.02 - 0.01 <= result.final_theta_deg <= 4.01


def test_fixed_pdos_without_the_position_are_refused():
    cfg = fast_config(canopen={"configure_pdos": False})
    with SimDrives.from_config(cfg) as drives:
        d = drives["tilt"]  # the drive's own TPDO1 maps only the statusword
        cob = d.node.get_data(OD.TPDO_COMM, 1)  # remapped as a drive must be: PDO off first
        d.node.set_data(
            OD.TPDO_COMM, 1, (int.from_bytes(cob, "little") | 1 << 31).to_bytes(4, "little")
        )
        d.node.set_data(OD.TPDO_MAP, 0, b"\x00")
        d.node.set_data(OD.TPDO_MAP, 0, b"\x01")
        d.node.set_data(OD.TPDO_COMM, 1, cob)
        head = CanopenHead(cfg)
        with pytest.raises(
            HeadInitError,
            match=r"axis tilt \(node 2\): no enabled TPDO maps 0x6064 position_actual",
        ):
            head.open()
        head.shutdown()


@pytest.mark.parametrize(
    ("pdo", "expected"),
    [
        ('rpdo1 = ["controlword"]\ntpdo1 = ["statusword", "position_actual"]', "0x607A"),
        ('rpdo1 = ["controlword", "target_positon"]', "did you mean 'target_position'"),
        ('rpdo1 = ["controlword", "controlword"]', "0x6040 controlword twice"),
        ("rpdo5 = []", "canopen.pdo.rpdo5: unknown key"),
        ('tpdo1 = "statusword"', "expected a list of object names"),
        (
            'tpdo1 = ["0x6041", "0x6064", "0x6041:1", "0x6061", "0x6060", "0x603F", "0x1001", '
            '"0x6081", "0x6083"]',
            "at most 8 objects",
        ),
    ],
)
def test_pdo_mapping_mistakes_are_one_line(pdo, expected):
    text = SIM_HEAD.read_text().replace("[guard]", f"[canopen.pdo]\n{pdo}\n\n[guard]", 1)
    with pytest.raises(HeadError) as err:
        loads_head_config(text, source="h.toml")
    assert expected in str(err.value)
    assert all(line.startswith("h.toml") for line in str(err.value).splitlines())


# ----------------------------------------------------------------------------- canopen's tables
def test_our_cia402_tables_agree_with_canopens_basenode402():
    """canopen's ``State402`` (behind ``BaseNode402``) is an independent reading of CiA 402-2:
    every statusword decodes to the same state, every enable step sends the controlword it
    lists for that transition."""
    from canopen.profiles.p402 import State402

    names = {s: s.name.replace("_", " ") for s in PowerState}
    for sw in range(0x10000):
        ours = decode_statusword(sw)
        theirs = next((n for n, (mask, val) in State402.SW_MASK.items() if sw & mask == val), None)
        assert (names[ours] if ours else None) == theirs, hex(sw)
    targets = {
        PowerState.SWITCH_ON_DISABLED: "READY TO SWITCH ON",
        PowerState.READY_TO_SWITCH_ON: "SWITCHED ON",
        PowerState.SWITCHED_ON: "OPERATION ENABLED",
        PowerState.QUICK_STOP_ACTIVE: "SWITCH ON DISABLED",
    }
    for state, cmd in ENABLE_PATH.items():
        assert State402.TRANSITIONTABLE[(names[state], targets[state])] == cmd.controlword


def test_a_mode_the_drive_does_not_support_is_refused():
    cfg = fast_config(canopen={"mode": "csp"})
    with SimDrives.from_config(cfg) as drives:
        drives["pan"].node.set_data(OD.SUPPORTED_MODES, 0, (1).to_bytes(4, "little"))  # PP only
        head = CanopenHead(cfg)
        with pytest.raises(HeadInitError) as err:
            head.open()
        head.shutdown()
    assert str(err.value) == (
        "axis pan (node 1): supported drive modes 0x6502 = 0x00000001 lack cyclic synchronous"
        " position (canopen.mode = 'csp')"
    )


def _dcf(tmp_path, node_id, baud_kbit):
    text = EDS.read_text() + f"\n[DeviceComissioning]\nNodeID={node_id}\nBaudrate={baud_kbit}\n"
    path = tmp_path / f"node{node_id}.dcf"
    path.write_text(text)
    return path


def test_a_dcf_must_be_commissioned_for_the_axis_node_and_bitrate(tmp_path):
    assert load_od(_dcf(tmp_path, 3, 1000), 3)[0x1400][1].default == 0x203
    with pytest.raises(HeadError, match=r"node2.dcf: DCF \[DeviceComissioning\] NodeID=2, but"):
        load_od(_dcf(tmp_path, 2, 1000), 3)
    cfg = _with_axis(fast_config(), "left", eds=_dcf(tmp_path, 3, 500))
    with SimDrives.from_config(cfg):
        head = CanopenHead(cfg)
        with pytest.raises(HeadInitError, match=r"Baudrate=500 kbit/s, but bus.bitrate = 1000000"):
            head.open()
        head.shutdown()
    cfg = _with_axis(fast_config(), "left", eds=_dcf(tmp_path, 3, 1000))
    with SimDrives.from_config(cfg), CanopenHead(cfg) as head:
        assert head.info()["axes"]["left"]["object_dictionary"].endswith("node3.dcf")


def test_optional_objects_missing_from_the_eds_are_shown_as_none(tmp_path):
    lean = _edit(tmp_path, drop_section="1008")
    lean.write_text(_without(lean.read_text(), "603F"))
    cfg = _with_axis(fast_config(), "tilt", eds=lean)
    with SimDrives.from_config(cfg) as drives, CanopenHead(cfg) as head:
        info = head.info()["axes"]["tilt"]
        assert info["device_name"] is None and info["error"] is None
        drives["tilt"].inject_fault(0x4210)  # the fault text comes from the EMCY alone
        wait_until(lambda: head.health().emcy, what="EMCY")
        with pytest.raises(HeadError, match="0x4210 excess temperature device"):
            head.enable()


def _without(text, section):
    start = text.index(f"[{section}]")
    end = text.index("\n[", start + 1)
    return text[:start] + text[end + 1 :]


def test_head_scan_names_an_identity_mismatch(tmp_path, capsys):
    import json

    from fuzzytune.cli.main import main

    text = SIM_HEAD.read_text().replace('eds = "drives/', f'eds = "{EDS.parent}/')
    text = text.replace("[axes.left]\nnode_id = 3\n", "[axes.left]\nnode_id = 3\nserial = 9\n")
    head = tmp_path / "h.toml"
    head.write_text(text)
    assert main(["head", "scan", "--head", str(head)]) == 1
    out = capsys.readouterr().out
    assert "node 3 (left): serial number 0x00000003 on the bus, 0x00000009 expected" in out
    assert main(["head", "scan", "--json", "--head", str(head)]) == 1
    nodes = json.loads(capsys.readouterr().out)["nodes"]
    assert [n["mismatch"] for n in nodes] == [[], [], [nodes[2]["mismatch"][0]], []]


def test_one_axis_can_have_its_own_pdo_mapping():
    """Mixed drive models on one head: [axes.left.pdo] overrides the head's mapping."""
    text = SIM_HEAD.read_text().replace(
        "[axes.left]\nnode_id = 3\n",
        '[axes.left]\nnode_id = 3\npdo = { rpdo1 = ["controlword"], rpdo2 = ["target_position"],'
        ' tpdo1 = ["position_actual", "statusword"] }\n',
    )
    cfg = loads_head_config(text, source=str(SIM_HEAD))
    fresh = fast_config()
    cfg = dataclasses.replace(cfg, bus=fresh.bus, guard=fresh.guard, loop=fresh.loop)
    with SimDrives.from_config(cfg), CanopenHead(cfg) as head:
        axes = head.info()["axes"]
        assert axes["left"]["rpdo"] == {
            "0x303": ["0x607A target_position"],
            "0x203": ["0x6040 controlword"],
        }
        assert axes["left"]["tpdo"] == {"0x183": ["0x6064 position_actual", "0x6041 statusword"]}
        assert axes["right"]["tpdo"] == {"0x184": ["0x6041 statusword", "0x6064 position_actual"]}
        head.enable()
        head.command({"left": 2.5, "right": 2.5})
        wait_until(lambda: abs(head.read_encoders().angles_deg["left"] - 2.5) < 0.01)
    bad = text.replace('rpdo1 = ["controlword"], ', "")
    with pytest.raises(HeadError, match=r"axes.left.pdo: expected 0x6040 controlword in exactly"):
        loads_head_config(bad, source="h.toml")


# ----------------------------------------------------------------------------- PDO packing
def test_pdo_layout_packs_and_unpacks_hand_computed_bytes():
    from fuzzytune.hardware.pdo import PdoLayout

    lay = PdoLayout(0x183, [(0x6041, 0, 16, False), (0x6064, 0, 32, True), (0x6061, 0, 8, True)])
    data = lay.pack({(0x6041, 0): 0x0637, (0x6064, 0): -2, (0x6061, 0): 8})
    assert data == bytes([0x37, 0x06, 0xFE, 0xFF, 0xFF, 0xFF, 0x08])  # little endian
    assert lay.unpack(data) == {(0x6041, 0): 0x0637, (0x6064, 0): -2, (0x6061, 0): 8}
    assert lay.unpack(data[:6]) is None  # too short for the mapping
    assert lay.pack({}) == bytes(7)  # objects not given are sent as 0
    with pytest.raises(ValueError, match=r"0x6064 position_actual = 2147483648 does not fit 32"):
        lay.pack({(0x6064, 0): 2**31})
    raw = PdoLayout(0x183, [(0x2000, 0, 24, None), (0x6041, 0, 16, False)])
    assert raw.unpack(b"\x01\x02\x03\x40\x02") == {(0x6041, 0): 0x0240}  # 24-bit kept raw


@pytest.mark.parametrize(
    ("text", "obj"),
    [
        ("statusword", (0x6041, 0)),
        ("0x6041", (0x6041, 0)),
        ("0x1a00:2", (0x1A00, 2)),
        ("0x1018:0x04", (0x1018, 4)),
        ("0x0", None),
        ("0x10000", None),
        ("6041", None),
        ("0x6041:100", None),
        ("Statusword", None),
    ],
)
def test_pdo_objects_by_name_or_hex(text, obj):
    from fuzzytune.hardware.pdo import parse_object

    assert parse_object(text) == obj


# ----------------------------------------------------------------------------- vendor layouts
DATA = ROOT / "tests" / "data" / "eds"


def _layout_config(name, **canopen):
    """A head file of tests/data/eds/ on a fresh virtual channel, CI timing."""
    from fuzzytune.hardware.config import load_head_config

    cfg = load_head_config(DATA / f"{name}.toml")
    fresh = fast_config()
    co = dataclasses.replace(cfg.canopen, **canopen)
    return dataclasses.replace(cfg, bus=fresh.bus, guard=fresh.guard, loop=fresh.loop, canopen=co)


def test_canopen_pdomap_save_still_writes_nothing_into_an_array_mapping():
    """The canopen bug fuzzytune works around (pdo.mapping_writes): PdoMap.save() clears
    sub-index 0 of an ARRAY mapping parameter, then iterates an SdoArray whose length it reads
    live from that sub-index (now 0). If this test fails, canopen fixed it."""
    import canopen

    from fuzzytune.hardware.eds import sim_dictionary

    cfg = _layout_config("array-mapping")
    with SimDrives.from_config(cfg) as drives:
        net = canopen.Network()
        net.connect(interface="virtual", channel=cfg.bus.channel)
        try:
            node = canopen.RemoteNode(1, load_od(DATA / "array-mapping.eds", 1))
            net.add_node(node)
            pdo = node.tpdo[1]
            pdo.read()
            pdo.clear()
            pdo.add_variable(0x6041)
            pdo.add_variable(0x6064)
            pdo.add_variable(0x6061)
            pdo.save()
            held = drives["pan"].node
            entries = [int.from_bytes(held.get_data(0x1A00, s), "little") for s in range(4)]
        finally:
            net.disconnect()
    assert entries[0] == 3  # the count is written ...
    assert entries[3] == 0  # ... but not the third entry: nothing was written to the array
    assert (
        sim_dictionary(DATA / "array-mapping.eds", 1)[0x1A00].__class__.__name__ == "_BoundedArray"
    )


def test_mapping_writes_follow_the_cia301_procedure():
    from fuzzytune.hardware.pdo import mapping_writes

    writes = mapping_writes(
        0x1800, 0x1A00, 0x40000183, [(0x6041, 0, 16), (0x6064, 0, 32)], trans_type=1
    )
    assert writes == [
        (0x1800, 1, 0xC0000183),  # PDO off (bit 31), RTR bit kept
        (0x1800, 2, 1),
        (0x1A00, 0, 0),  # mapping off
        (0x1A00, 1, 0x60410010),
        (0x1A00, 2, 0x60640020),
        (0x1A00, 0, 2),  # mapping on
        (0x1800, 1, 0x40000183),  # PDO on
    ]
    assert mapping_writes(0x1400, 0x1600, 0x80000203, [], trans_type=None)[-1] == (0x1400, 1, 0x203)


def test_sim_dictionary_keeps_the_vendor_layout_and_defaults(tmp_path):
    from canopen.objectdictionary import ODArray

    from fuzzytune.hardware.eds import capacity, eds_identity, sim_dictionary

    od = sim_dictionary(DATA / "array-mapping.eds", 5)
    assert isinstance(od[0x1600], ODArray) and capacity(od[0x1600]) == 8
    assert 9 not in od[0x1600] and 8 in od[0x1600]
    assert od[0x6007].default == 0 and 0x1402 not in od  # two RPDOs
    assert od[0x1018][4].default == 0x10005  # $NODEID resolved
    assert eds_identity(od) == {}  # [DeviceInfo] placeholders 0 are no identity
    guarding = sim_dictionary(DATA / "node-guarding.eds", 5)
    assert 0x1016 not in guarding and 0x1017 not in guarding and 0x100C in guarding
    assert eds_identity(guarding) == {
        "vendor_id": 0xFB,
        "product_code": 0x20610000,
        "revision": 0x21210000,
    }
    three = sim_dictionary(DATA / "three-entry.eds", 5)
    assert capacity(three[0x1A00]) == 3 and capacity(three[0x1016]) == 1  # CompactSubObj=1
    assert 0x6084 not in three
    assert sim_dictionary(None, 5)[0x6007].default == 0  # the built-in one, like vendors ship


def test_the_simulated_drive_refuses_what_a_drive_refuses(tmp_path):
    """SDO aborts of the vendor-like sim: read-only object, sub-index beyond an ARRAY's
    entries, non-mappable object, mapping while the PDO is valid, more than 64 bits."""
    import canopen

    ro = tmp_path / "ro.eds"
    text = (DATA / "array-mapping.eds").read_text()
    target = "ParameterName=Target position\nObjectType=0x7\nDataType=0x0004\nAccessType=rww"
    assert target in text
    ro.write_text(text.replace(target, target.replace("rww", "ro")))
    cfg = _with_axis(_layout_config("array-mapping"), "pan", eds=ro)
    with SimDrives.from_config(cfg):
        net = canopen.Network()
        net.connect(interface="virtual", channel=cfg.bus.channel)
        try:
            node = canopen.RemoteNode(1, build_cia402_od(1))
            net.add_node(node)
            node.sdo.RESPONSE_TIMEOUT = 0.3

            def abort(index, sub, value, size=4):
                try:
                    node.sdo.download(index, sub, value.to_bytes(size, "little"))
                except canopen.SdoAbortedError as err:
                    return err.code
                return None

            assert abort(0x607A, 0, 5) == 0x06010002  # read-only
            assert abort(0x6007, 0, 4, 2) == 0x06090031  # HighLimit=0x3
            assert abort(0x6007, 0, 0xFFFD, 2) == 0x06090032  # -3 < LowLimit=0xFFFE (-2)
            assert abort(0x6007, 0, 3, 2) is None
            assert abort(0x1A00, 1, 0x60410010) == 0x08000022  # TPDO1 still valid
            assert abort(0x1800, 1, 0x80000181) is None  # switch it off
            assert abort(0x1A00, 1, 0x60410010) == 0x08000022  # sub 0 still 2
            assert abort(0x1A00, 0, 0, 1) is None
            assert abort(0x1A00, 9, 0x60410010) == 0x06090011  # ARRAY of 8 entries
            assert abort(0x1A00, 0, 9, 1) == 0x06090030  # more objects than entries
            assert abort(0x1A00, 1, 0x20000020) == 0x06040041  # 0x2000 is not mappable
            assert abort(0x1A00, 1, 0x60640020) is None
            assert abort(0x1A00, 2, 0x60640020) is None
            assert abort(0x1A00, 3, 0x60410010) is None
            assert abort(0x1A00, 0, 3, 1) == 0x06040042  # 80 bits
            assert abort(0x1A00, 0, 2, 1) is None
        finally:
            net.disconnect()


def test_a_mapping_that_does_not_fit_is_refused_before_anything_is_written():
    import can

    cfg = _layout_config("three-entry")
    four = {1: ((0x6041, 0), (0x6064, 0), (0x6061, 0), (0x1001, 0))}
    cfg = _with_axis(cfg, "tilt", tpdo=four, rpdo=cfg.canopen.rpdo)
    seen: list[can.Message] = []
    observer = can.Bus(interface="virtual", channel=cfg.bus.channel)
    notifier = can.Notifier(observer, [seen.append], timeout=0.05)
    try:
        with SimDrives.from_config(cfg):
            head = CanopenHead(cfg)
            with pytest.raises(HeadInitError) as err:
                head.open()
            head.shutdown()
    finally:
        notifier.stop()
        observer.shutdown()
    assert str(err.value) == (
        f"{DATA / 'three-entry.eds'}: entry 0x1A00: the TPDO1 mapping parameter holds 3 objects"
        " (sub-indices 1..3), the head file maps 4"
    )
    sdo = [m for m in seen if 0x601 <= m.arbitration_id <= 0x604]
    touched = {int.from_bytes(m.data[1:3], "little") for m in sdo}
    assert not [i for i in touched if 0x1400 <= i <= 0x1BFF]  # no PDO object touched
    assert not [m for m in sdo if m.arbitration_id == 0x602]  # nothing sent to the drive


def test_a_drive_holding_less_than_its_eds_says_is_named_in_one_line(tmp_path):
    """The master's EDS says 8 entries, the drive has 3 (an old firmware): the drive's abort
    names the PDO and the entry."""
    text = (DATA / "array-mapping.eds").read_text()
    for sub in range(4, 9):
        text = _without(text, f"1A00sub{sub}")
    small = tmp_path / "small.eds"
    small.write_text(text.replace("SubNumber=9", "SubNumber=4"))
    four = {1: ((0x6041, 0), (0x6064, 0), (0x6061, 0), (0x1001, 0))}
    master = _with_axis(
        _layout_config("array-mapping"), "pan", tpdo=four, rpdo={1: ((0x6040, 0), (0x607A, 0))}
    )
    drive = _with_axis(master, "pan", eds=small)
    with SimDrives.from_config(drive):
        head = CanopenHead(master)
        with pytest.raises(HeadInitError) as err:
            head.open()
        head.shutdown()
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith("axis pan (node 1): TPDO1: the drive refused 0x1A00:04 = 0x10010008:")
    assert "0x06090011" in msg


@pytest.fixture(scope="module")
def paper():
    """The paper's controller, live (freezing it would cost seconds; the loop takes any
    controller with ``input_names`` and ``step``)."""
    from fuzzytune.engines.fast import FastEngine
    from fuzzytune.formats.toml import load_rulebase

    return FastEngine(load_rulebase(ROOT / "rulebases" / "vergence-paper.toml"))


@pytest.mark.parametrize(
    ("name", "supervision"),
    [
        ("array-mapping", "heartbeat"),
        ("node-guarding", "node_guarding"),
        ("three-entry", "heartbeat"),
    ],
)
def test_the_closed_loop_converges_on_each_vendor_layout(paper, tmp_path, name, supervision):
    """The virtual head's drives present the layout's dictionary (ARRAY records, node
    guarding only, 3-entry records without 0x6084; 0x6007 = 0 in each): bring-up sets the
    fail-safe, maps the PDOs, and the paper's controller converges. (array-mapping.eds
    leaves its [DeviceInfo] identity 0: bring-up must not compare the drive's 0x1018 with
    those placeholders.)"""
    from fuzzytune.hardware.loop import run_head

    cfg = _layout_config(name)
    seen = {}

    def ready(head, drives):
        seen["supervision"] = {
            a: head.info()["axes"][a].get("supervision") for a in ("pan", "left")
        }
        seen["abort"] = {a: drives[a].node.get_data(0x6007, 0) for a in ("pan", "left")}

    result = run_head(
        paper,
        cfg,
        tmp_path / "out",
        scene="person",
        arm=True,
        start_theta_deg=8.0,
        max_steps=30,
        on_ready=ready,
    )
    assert result.reason == "converged", result.message
    assert abs(result.final_theta_deg - 2.0) < 1.0
    assert set(seen["abort"].values()) == {(2).to_bytes(2, "little")}  # 0x6007 set at bring-up
    assert set(seen["supervision"].values()) <= {supervision, None}


# ----------------------------------------------------------------------------- identity rules
@pytest.mark.parametrize(
    ("head", "from_eds", "bus", "expected"),
    [
        ({}, {}, {"revision": 0x00020007}, []),  # nothing to compare
        ({}, {"revision": 0x00020000}, {"revision": 0x00020007}, []),  # a firmware build
        ({}, {"revision": 0x00020000}, {"revision": 0x00030000}, ["major 0x0002 expected"]),
        ({"revision": 0x00020003}, {}, {"revision": 0x00020007}, []),  # major by default
        (
            {"revision": 0x00020003, "revision_match": "exact"},
            {},
            {"revision": 0x00020007},
            ["revision 0x00020007 on the bus, 0x00020003 expected (the head file)"],
        ),
        ({"revision": 0x00020003, "revision_match": "none"}, {}, {"revision": 0x00990000}, []),
        ({"product_code": 5}, {"product_code": 6}, {"product_code": 5}, []),  # head file first
        (
            {},
            {"product_code": 6},
            {"product_code": 5},
            ["product code 0x00000005 on the bus, 0x00000006 expected (x.eds)"],
        ),
        ({"serial": 9}, {}, {"serial": None}, ["serial number: none on the bus, 0x00000009"]),
    ],
)
def test_identity_from_the_head_file_first_then_the_eds(head, from_eds, bus, expected):
    from pathlib import Path

    from fuzzytune.hardware.canopen_head import identity_problems
    from fuzzytune.hardware.config import AxisConfig

    axis = AxisConfig(name="left", node_id=3, counts_per_deg=1.0, eds=Path("x.eds"), **head)
    ident = {"vendor_id": 1, "product_code": 5, "revision": 0x00020000, "serial": 3} | bus
    problems = identity_problems(ident, axis, from_eds)
    assert len(problems) == len(expected)
    for got, want in zip(problems, expected, strict=True):
        assert want in got, got


def test_head_scan_says_what_to_copy_into_the_head_file(tmp_path, capsys):
    from fuzzytune.cli.main import main
    from fuzzytune.hardware.config import load_head_config

    text = (DATA / "node-guarding.toml").read_text().replace('eds = "', f'eds = "{DATA}/')
    text = text.replace(
        "[axes.left]\nnode_id = 3\n", "[axes.left]\nnode_id = 3\nserial = 0x10003\n"
    )
    head = tmp_path / "h.toml"
    head.write_text(
        text.replace(
            'channel = "fuzzytune-node-guarding"', f'channel = "test-{time.monotonic_ns()}"'
        )
    )
    assert main(["head", "scan", "--head", str(head)]) == 0
    out = capsys.readouterr().out
    assert (
        f"copy into [axes.pan] of {head}: vendor_id = 0x000000FB, product_code = 0x20610000,"
        " revision = 0x21210013, serial = 0x00010001"
    ) in out
    assert (
        "copy into [axes.left] of" in out
        and "serial" not in out.split("[axes.left]")[1].split("\n")[0]
    )
    from fuzzytune.cli.cmd_head import _identity_to_copy  # what --json puts in "head_file"

    row = {"vendor_id": "0x1", "product_code": "0x2", "revision": "0x3", "serial": None}
    left = load_head_config(head).axes["left"]
    assert _identity_to_copy(row, left) == {
        "vendor_id": "0x1",
        "product_code": "0x2",
        "revision": "0x3",
    }


def test_negative_defaults_survive_the_eds_writer(tmp_path):
    """canopen 2.4.1 writes a negative default as "0x-3"; export_eds writes "-0x3"."""
    from canopen.objectdictionary import ObjectDictionary, ODVariable, datatypes

    from fuzzytune.hardware.eds import export_eds

    od = ObjectDictionary()
    var = ODVariable("Interpolation time index", 0x60C2, 0)
    var.data_type, var.access_type, var.default = datatypes.INTEGER8, "rw", -3
    od.add_object(var)
    path = tmp_path / "neg.eds"
    assert "DefaultValue=-0x3" in export_eds(od, path)
    assert load_od(path, 1)[0x60C2].default == -3


def test_a_const_mapping_that_is_the_head_files_is_used_as_it_is(tmp_path):
    """A drive whose TPDO1 mapping is fixed (const count and entries, as the head file maps):
    the check accepts it, and bring-up writes no entry the drive would refuse."""
    text = (DATA / "three-entry.eds").read_text()
    for sub in (0, 1, 2):
        section = f"[1a00sub{sub}]"
        start = text.index(section)
        line = text.index("AccessType=rw", start)
        text = text[:line] + "AccessType=const" + text[line + len("AccessType=rw") :]
    fixed = tmp_path / "fixed.eds"
    fixed.write_text(text)
    cfg = _layout_config("three-entry")
    two = {1: ((0x6041, 0), (0x6064, 0))}
    axes = {
        a: dataclasses.replace(c, eds=fixed, tpdo=two, rpdo=cfg.canopen.rpdo)
        for a, c in cfg.axes.items()
    }
    cfg = dataclasses.replace(cfg, axes=axes, canopen=dataclasses.replace(cfg.canopen, mode="csp"))
    with SimDrives.from_config(cfg), CanopenHead(cfg) as head:
        assert head.info()["axes"]["pan"]["tpdo"] == {
            "0x181": ["0x6041 statusword", "0x6064 position_actual"]
        }
        head.enable()
        head.command({"left": 1.5, "right": 1.5})
        wait_until(lambda: abs(head.read_encoders().angles_deg["left"] - 1.5) < 0.01)


def test_a_dictionary_read_twice_is_parsed_once_and_each_caller_owns_its_copy(
    tmp_path, monkeypatch
):
    from fuzzytune.hardware import eds as eds_module

    path = tmp_path / "drive.eds"
    path.write_text((DATA / "node-guarding.eds").read_text())
    parsed = []
    original = eds_module._parse_od

    def counting(path, text, node_id):
        parsed.append(node_id)
        return original(path, text, node_id)

    monkeypatch.setattr(eds_module, "_parse_od", counting)
    a, b = load_od(path, 3), load_od(path, 3)
    assert parsed == [3] and a is not b
    a[0x6007].access_type = "ro"  # a test (or a simulated quirk) changes its copy only
    assert b[0x6007].access_type != "ro" and load_od(path, 3)[0x6007].access_type != "ro"
    assert load_od(path, 4)[0x1400][1].default == 0x204  # $NODEID resolved per node id
    assert parsed == [3, 4]
    path.write_text(path.read_text().replace("[1000]", "; edited\n[1000]", 1))
    load_od(path, 3)
    assert parsed == [3, 4, 3]  # other bytes: parsed again
