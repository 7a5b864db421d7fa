"""``fuzzytune head validate``: a head file and every EDS/DCF checked against it, without a bus.

- the seeded faults of ``tests/data/eds/seeded-faults.eds`` (read-only 0x607A and 0x6007, a
  non-mappable 0x6064, a 3-entry 0x1A00 asked to hold 4 objects, a missing 0x6061, ``const``
  mapping entries with ``configure_pdos = true``) are found, one line each and nothing else;
- each check also on its own, by editing a good vendor-like EDS (access types, record
  capacity of RECORD and ARRAY mapping parameters, PDO counts, mode objects, supervision);
- the layouts that must pass do (ARRAY mapping, node guarding only, 3-entry records without
  0x6084), with the supervision chosen from what the EDS offers;
- no bus is opened (``validate``, and ``info`` before it opens one); ``--json``; exit codes.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from _hardware_support import ROOT, leak_check

from fuzzytune.cli.main import main
from fuzzytune.hardware.config import load_head_config, loads_head_config

DATA = ROOT / "tests" / "data" / "eds"
SEEDED = DATA / "seeded-faults.toml"
FAULTY = DATA / "seeded-faults.eds"

#: One line per seeded fault of seeded-faults.eds (file, entry, what was expected).
SEEDED_LINES = [
    f"{FAULTY}: entry 0x6061 modes_display: missing; fuzzytune needs it",
    f"{FAULTY}: entry 0x607A target_position: access type 'ro', expected a writable one",
    f"{FAULTY}: entry 0x6007: access type 'ro', expected a writable one",
    f"{FAULTY}: entry 0x1600:02: access type 'const' fixes 0x60FF0020; the head file maps"
    " 0x607A target_position there (RPDO1)",
    f"{FAULTY}: entry 0x6064 position_actual: not PDO-mappable (PDOMapping=0); the head file"
    " maps it in TPDO1",
    f"{FAULTY}: entry 0x1A00: the TPDO1 mapping parameter holds 3 objects (sub-indices 1..3),"
    " the head file maps 4",
]


@pytest.fixture(autouse=True)
def _no_leaks():
    yield from leak_check()


@pytest.fixture
def no_bus(monkeypatch):
    """Fail the test if anything opens a CAN bus."""
    import can

    opened = []

    def refuse(*args, **kwargs):
        opened.append(kwargs)
        raise AssertionError("a CAN bus was opened")

    monkeypatch.setattr(can, "Bus", refuse)
    return opened


def _validate(capsys, *argv):
    code = main(["head", "validate", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


# ----------------------------------------------------------------------------- seeded faults
def test_every_seeded_fault_is_one_line_without_a_bus(capsys, no_bus):
    code, out, err = _validate(capsys, SEEDED)
    assert code == 1 and not no_bus
    problems = [line for line in out.splitlines() if ": entry " in line]
    assert len(problems) == len(SEEDED_LINES), problems
    for expected in SEEDED_LINES:
        assert sum(line.startswith(expected) for line in problems) == 1, expected
    assert err.strip() == f"{SEEDED}: 6 problem(s)"
    # the other three axes use a good EDS and say what fuzzytune does with it
    axes = {line.split()[0]: line for line in out.splitlines() if " node " in line[:16]}
    assert "supervision node_guarding (guard time 20 ms x life time factor 10)" in axes["pan"]
    assert "0x6007 writable (EDS default 0, set to 2)" in axes["pan"]
    assert "0x6007 NOT writable" in axes["left"]


def test_validate_json_is_one_document(capsys, no_bus):
    code, out, _ = _validate(capsys, "--json", SEEDED)
    doc = json.loads(out)
    assert code == 1 and doc["ok"] is False and len(doc["problems"]) == 6
    left = next(a for a in doc["axes"] if a["axis"] == "left")
    assert left["problems"] == doc["problems"]
    assert left["pdo_records"]["TPDO1"] == {
        "mapping": "0x1A00",
        "object_type": "RECORD",
        "capacity": 3,
    }
    assert left["abort_connection_option_0x6007"] == {
        "present": True,
        "writable": False,
        "default": 0,
    }
    pan = doc["axes"][0]
    assert pan["supervision"] == "node_guarding" and pan["problems"] == []
    assert pan["supervision_timing"] == {
        "guard_time_ms": 20,
        "life_time_factor": 10,
        "life_time_ms": 200,
    }
    assert pan["error_behaviour_0x1029"]["writable"] is True
    assert {k: doc["sync"][k] for k in ("sync", "source", "sync_period_s")} == {
        "sync": "auto",
        "source": "thread",
        "sync_period_s": 0.005,
    }


@pytest.mark.parametrize(
    ("name", "supervision", "record"),
    [
        (
            "array-mapping",
            "heartbeat",
            {"mapping": "0x1A00", "object_type": "ARRAY", "capacity": 8},
        ),
        (
            "node-guarding",
            "node_guarding",
            {"mapping": "0x1A00", "object_type": "RECORD", "capacity": 8},
        ),
        ("three-entry", "heartbeat", {"mapping": "0x1A00", "object_type": "RECORD", "capacity": 3}),
    ],
)
def test_the_vendor_like_layouts_pass(capsys, no_bus, name, supervision, record):
    code, out, err = _validate(capsys, "--json", DATA / f"{name}.toml")
    doc = json.loads(out)
    assert code == 0 and doc["ok"] and doc["problems"] == [], doc["problems"]
    assert {a["supervision"] for a in doc["axes"]} == {supervision}
    assert doc["axes"][2]["pdo_records"]["TPDO1"] == record
    assert doc["axes"][0]["abort_connection_option_0x6007"]["default"] == 0  # like vendors ship


def test_the_bundled_head_files_validate(capsys, no_bus):
    shown = {}
    for head in ("sim-head.toml", "example-canopen.toml"):
        code, out, err = _validate(capsys, ROOT / "heads" / head)
        assert code == 0, err
        shown[head] = out.splitlines()[0]
    # the SYNC source is said first: "auto" = native periodic send where the interface has it
    assert shown["sim-head.toml"].endswith(
        "sim-head.toml: SYNC every 5 ms from fuzzytune's cycle thread (canopen.sync = 'auto';"
        " auto: 'virtual' has no native periodic send (python-can's is a thread))"
    )
    assert "SYNC every 10 ms from python-can's bus.send_periodic" in shown["example-canopen.toml"]
    assert "'socketcan' sends periodic frames natively" in shown["example-canopen.toml"]


# ----------------------------------------------------------------------------- each check alone
GOOD = DATA / "three-entry.eds"  # lowercase hex, VARs without ObjectType, CompactSubObj 0x1016


def _variant(tmp_path, source, edits=(), drop=(), name="drive.eds"):
    """A copy of ``source`` with ``(section, key, value)`` edits and sections dropped."""
    text = source.read_text()
    for section in drop:
        start = text.lower().index(f"[{section.lower()}]")
        end = text.find("\n[", start + 1)
        text = text[:start] + (text[end + 1 :] if end >= 0 else "")
    for section, key, value in edits:
        start = text.lower().index(f"[{section.lower()}]")
        line = text.index(f"\n{key}=", start) + 1
        stop = text.index("\n", line)
        text = text[:line] + f"{key}={value}" + text[stop:]
    path = tmp_path / name
    path.write_text(text)
    return path


def _head(tmp_path, eds, *, canopen="", pdo="", axis_extra=""):
    """A head file whose four axes use ``eds`` (three-entry.toml's other settings), with
    ``[canopen]`` keys set, ``[canopen.pdo]`` replaced."""
    import re

    text = (DATA / "three-entry.toml").read_text()
    text = text.replace('eds = "three-entry.eds"', f'eds = "{eds}"')
    if pdo:
        start = text.index("[canopen.pdo]")
        text = text[:start] + pdo + text[text.index("\n\n", start) + 1 :]
    for line in filter(None, canopen.splitlines()):
        key = line.split("=")[0].strip()
        text, n = re.subn(rf"(?m)^{key} = .*$", line, text, count=1)
        if not n:
            text = text.replace("[canopen]\n", f"[canopen]\n{line}\n", 1)
    if axis_extra:
        text = text.replace(
            "[axes.left]\nnode_id = 3\n", f"[axes.left]\nnode_id = 3\n{axis_extra}\n"
        )
    path = tmp_path / "head.toml"
    path.write_text(text)
    return path


def _problems(capsys, head):
    code, out, _ = _validate(capsys, "--json", head)
    doc = json.loads(out)
    assert code == (1 if doc["problems"] else 0)
    return doc["problems"]


PP_MAP = (
    '[canopen.pdo]\nrpdo1 = ["controlword", "target_position"]\n'
    'tpdo1 = ["statusword", "position_actual"]\n'
)


@pytest.mark.parametrize(
    ("edits", "drop", "canopen", "pdo", "expected"),
    [
        (
            [("6040", "AccessType", "ro")],
            [],
            "",
            "",
            "entry 0x6040 controlword: access type 'ro', expected a writable one",
        ),
        (
            [("6041", "AccessType", "wo")],
            [],
            "",
            "",
            "entry 0x6041 statusword: access type 'wo', expected a readable one",
        ),
        (
            [("6064", "PDOMapping", "0")],
            [],
            "",
            "",
            "entry 0x6064 position_actual: not PDO-mappable",
        ),
        (
            [("6041", "DataType", "0x0007")],
            [],
            "",
            PP_MAP,
            "entry 0x6041 statusword: data type 0x0007 (UNSIGNED32), expected UNSIGNED16",
        ),
        (
            [],
            ["6081"],
            "",
            "",
            "entry 0x6081 profile_velocity: missing; fuzzytune needs it (the profile position",
        ),
        (
            [],
            ["6007"],
            "",
            "",
            "entry 0x6007: missing; fuzzytune needs it (abort connection option code",
        ),
        (
            [
                ("1a00sub1", "AccessType", "const"),
                ("1a00sub1", "DefaultValue", "0x60410010"),
                ("1a00sub2", "AccessType", "const"),
                ("1a00sub2", "DefaultValue", "0x60610008"),
            ],
            [],
            "",
            PP_MAP,
            "entry 0x1A00:02: access type 'const' fixes 0x60610008; the head file maps 0x6064"
            " position_actual there (TPDO1)",
        ),
        (
            [("1a00sub0", "AccessType", "const")],
            [],
            "",
            "",
            "entry 0x1A00:00: access type 'const': the TPDO1 mapping is fixed and is not the"
            " head file's",
        ),
        (
            [("1800sub1", "AccessType", "ro")],
            [],
            "",
            "",
            "entry 0x1800:01: access type 'ro': fuzzytune switches TPDO1 off and on while"
            " mapping it",
        ),
        (
            [("1800sub2", "AccessType", "const"), ("1800sub2", "DefaultValue", "0xfe")],
            [],
            "",
            "",
            "entry 0x1800:02: access type 'const' with transmission type 254; fuzzytune needs 1"
            " for TPDO1 (every SYNC)",
        ),
        (
            [("DeviceInfo", "NrOfRXPDO", "1")],
            [],
            "",
            PP_MAP.replace(
                'rpdo1 = ["controlword", "target_position"]',
                'rpdo1 = ["controlword"]\nrpdo2 = ["target_position"]',
            ),
            "RPDO2: the head file maps RPDO2; the EDS declares NrOfRXPDO=1",
        ),
        (
            [],
            [
                "1401",
                "1401sub0",
                "1401sub1",
                "1401sub2",
                "1601",
                "1601sub0",
                "1601sub1",
                "1601sub2",
                "1601sub3",
            ],
            "",
            PP_MAP.replace(
                'rpdo1 = ["controlword", "target_position"]',
                'rpdo1 = ["controlword"]\nrpdo2 = ["target_position"]',
            ),
            "entry 0x1401: missing; needed for RPDO2",
        ),
        (
            [("6502", "DefaultValue", "0x1")],
            [],
            'mode = "csp"',
            "",
            "entry 0x6502: default 0x00000001 lacks cyclic synchronous position (bit 7)",
        ),
        (
            [],
            ["1016", "1017"],
            'supervision = "heartbeat"',
            "",
            "supervision: supervision = 'heartbeat' needs 0x1016:01 missing; 0x1017 missing",
        ),
        (
            [],
            ["1016", "1017", "100c"],
            "",
            "",
            "supervision: neither heartbeat (0x1016:01 missing; 0x1017 missing) nor node"
            " guarding (0x100C missing)",
        ),
        (
            [("100d", "AccessType", "ro")],
            ["1016"],
            "",
            "",
            "nor node guarding (0x100D access type 'ro', expected a writable one",
        ),
        (
            [("6007", "HighLimit", "0x1")],
            [],
            "",
            "",
            "entry 0x6007: the EDS allows -2..1 (LowLimit..HighLimit), fuzzytune writes 2"
            " (abort_connection_option)",
        ),
    ],
    ids=[
        "ro-6040",
        "wo-6041",
        "unmappable",
        "datatype",
        "pp-6081",
        "no-6007",
        "const-entry",
        "const-count",
        "ro-cob-id",
        "const-trans-type",
        "pdo-count",
        "no-rpdo2",
        "mode-bits",
        "asked-heartbeat",
        "no-supervision",
        "ro-100d",
        "limit-6007",
    ],
)
def test_each_check_finds_its_fault_in_one_line(
    capsys, no_bus, tmp_path, edits, drop, canopen, pdo, expected
):
    eds = _variant(tmp_path, GOOD, edits, drop)
    problems = _problems(capsys, _head(tmp_path, eds.name, canopen=canopen, pdo=pdo))
    assert len(problems) == 1, problems
    assert problems[0].startswith(f"{eds}: ") and expected in problems[0], problems[0]


def test_the_capacity_of_an_array_mapping_parameter_counts(capsys, no_bus, tmp_path):
    """An ARRAY (ObjectType 8) 0x1A00 listing 3 entries holds 3, although canopen's ODArray
    would make up any sub-index from its first entry."""
    eds = _variant(
        tmp_path,
        DATA / "array-mapping.eds",
        [("1A00", "SubNumber", "4")],
        [f"1A00sub{s}" for s in range(4, 9)],
    )
    pdo = (
        '[canopen.pdo]\nrpdo1 = ["controlword", "target_position"]\n'
        'tpdo1 = ["statusword", "position_actual", "modes_display", "error_register"]\n'
    )
    problems = _problems(capsys, _head(tmp_path, eds.name, pdo=pdo))
    assert problems == [
        f"{eds}: entry 0x1A00: the TPDO1 mapping parameter holds 3 objects (sub-indices 1..3),"
        " the head file maps 4"
    ]


def test_pp_without_profile_deceleration_passes(capsys, no_bus):
    """CiA 402 lets a drive decelerate with 0x6083: three-entry.eds has no 0x6084."""
    assert "[6084]" not in GOOD.read_text()
    assert _problems(capsys, DATA / "three-entry.toml") == []


def test_fixed_pdos_are_not_checked_for_writability(capsys, no_bus, tmp_path):
    """configure_pdos = false: fuzzytune reads the drive's mapping, writes none."""
    edits = [("1a00sub0", "AccessType", "const"), ("1800sub1", "AccessType", "ro")]
    eds = _variant(tmp_path, GOOD, edits)
    assert len(_problems(capsys, _head(tmp_path, eds.name))) == 2
    assert _problems(capsys, _head(tmp_path, eds.name, canopen="configure_pdos = false")) == []


def test_a_shared_eds_reports_each_problem_once(capsys, no_bus, tmp_path):
    eds = _variant(tmp_path, GOOD, [("607a", "AccessType", "ro")])
    problems = _problems(capsys, _head(tmp_path, eds.name))  # four axes, one file
    assert problems == [
        f"{eds}: entry 0x607A target_position: access type 'ro', expected a writable one (rw, wo,"
        " rww); fuzzytune writes it (the set-point; bring-up sets it to 0x6064)"
    ]


def test_unreadable_eds_and_dcf_bitrate_are_problems(capsys, no_bus, tmp_path):
    (tmp_path / "broken.eds").write_text("[1000]\nParameterName=x\nDataType=zz\n")
    problems = _problems(capsys, _head(tmp_path, "broken.eds"))
    assert problems == [
        f'{tmp_path / "broken.eds"}: EDS file: cannot read an entry: ValueError("invalid literal'
        f" for int() with base 0: 'zz'\")"
    ]
    dcf = tmp_path / "node.dcf"
    dcf.write_text(GOOD.read_text() + "\n[DeviceComissioning]\nBaudrate=500\n")
    problems = _problems(capsys, _head(tmp_path, "node.dcf"))
    assert problems == [
        f"{dcf}: DCF [DeviceComissioning] Baudrate=500 kbit/s, but bus.bitrate = 1000000 bit/s"
    ]


# ----------------------------------------------------------------------------- head file, exits
def test_head_file_problems_are_listed_with_exit_1(capsys, no_bus, tmp_path):
    head = _head(
        tmp_path, "three-entry.eds", canopen='abort_connection_option = 0\nsupervision = "guarding"'
    )
    head.write_text(head.read_text().replace('"three-entry.eds"', f'"{GOOD}"'))
    code, out, _ = _validate(capsys, head)
    lines = out.splitlines()
    assert code == 1 and len(lines) == 2
    assert any(
        "canopen.abort_connection_option: expected one of 1 (fault), 2 (disable voltage), 3"
        " (quick stop), got 0 (0 = no reaction" in x
        for x in lines
    )
    assert any(
        "canopen.supervision: expected one of 'auto', 'heartbeat', 'node_guarding', got 'guarding'"
        in x
        for x in lines
    )


def test_a_missing_head_file_is_bad_input(capsys, tmp_path):
    code, _, err = _validate(capsys, tmp_path / "nope.toml")
    assert code == 2 and err.startswith("fuzzytune: error:") and "nope.toml" in err
    assert main(["head", "validate", "--head", str(SEEDED)]) == 1  # --head works too
    capsys.readouterr()


def test_head_info_checks_the_dictionaries_before_opening_the_bus(capsys, monkeypatch):
    import fuzzytune.hardware.canopen_head as ch

    def no_bus(*args, **kwargs):
        raise AssertionError("bus opened before the dictionaries were checked")

    monkeypatch.setattr(ch, "_open_bus", no_bus)
    code = main(["head", "info", "--head", str(SEEDED)])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.splitlines()
    assert lines[0].startswith(f"fuzzytune: error: {FAULTY}: entry 0x6061")
    assert len(lines) == len(SEEDED_LINES) and "Traceback" not in err


def test_config_keys_reach_the_axes():
    cfg = load_head_config(DATA / "node-guarding.toml")
    assert {a.supervision for a in cfg.axes.values()} == {"auto"}
    assert {(a.guard_time_s, a.life_time_factor) for a in cfg.axes.values()} == {(0.02, 10)}
    text = (
        (DATA / "node-guarding.toml")
        .read_text()
        .replace(
            "[axes.left]\nnode_id = 3\n",
            '[axes.left]\nnode_id = 3\nsupervision = "node_guarding"\nabort_connection_option = 3\n'
            "guard_time_s = 0.05\n",
        )
    )
    left = loads_head_config(text, source=str(DATA / "x.toml")).axes["left"]
    assert (left.supervision, left.abort_connection_option) == ("node_guarding", 3)
    assert (left.guard_time_s, left.life_time_factor) == (0.05, 4)  # ceil(0.2 / 0.05)
    assert Path(left.eds).name == "node-guarding.eds"


def test_bus_options_are_checked_too(capsys, no_bus, tmp_path):
    head = _head(tmp_path, str(GOOD))
    head.write_text(
        head.read_text().replace("[canopen]\n", "[bus.options]\nbogus = 1\n\n[canopen]\n", 1)
    )
    code, out, _ = _validate(capsys, head)
    assert code == 1 and f"{head}: bus.options.bogus: unknown option for interface 'virtual'" in out
