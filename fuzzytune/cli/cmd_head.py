"""``fuzzytune head validate|scan|info|jog|stop|reset-fault``: bring-up commands for the CAN
head.

``validate`` reads the head file and every axis' EDS/DCF and checks them against each other
without opening the bus (:func:`fuzzytune.hardware.eds.check_head`); ``info`` runs the same
check first. Exit codes as everywhere (``docs/cli.md``): 0 done, 1 ``validate``/``scan``
found problems, 2 bad input (a head file or EDS the head cannot use), 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import sys
import time
from pathlib import Path
from typing import cast


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("head", help="bring-up of the CAN head (scan, info, jog, stop, reset)")
    hs = p.add_subparsers(dest="head_command", metavar="ACTION", required=True)

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--head", required=True, type=Path, help="head config TOML")
        q.add_argument("-v", "--verbose", action="store_true", help="log progress")

    q = hs.add_parser(
        "validate", help="check the head file and every EDS/DCF against it, without a bus"
    )
    q.add_argument("head_file", nargs="?", type=Path, metavar="HEAD.toml", help="head file")
    q.add_argument("--head", type=Path, help="head config TOML (instead of HEAD.toml)")
    q.add_argument("--json", action="store_true", help="print one JSON document")
    q.add_argument("-v", "--verbose", action="store_true", help="log progress")
    q.set_defaults(func=_validate)
    q = hs.add_parser("scan", help="list the nodes answering on the bus, with their identity")
    common(q)
    q.add_argument("--json", action="store_true", help="print JSON instead of a table")
    q.set_defaults(func=_scan)
    q = hs.add_parser("info", help="drive identity, PDO mapping, state, fault, position")
    common(q)
    q.add_argument("--json", action="store_true", help="print JSON only")
    q.set_defaults(func=_info)
    q = hs.add_parser("jog", help="move one axis by DELTA degrees (needs --arm)")
    common(q)
    q.add_argument("axis", choices=("pan", "tilt", "left", "right"))
    q.add_argument("delta_deg", type=float, help="relative move, deg")
    q.add_argument("--arm", action="store_true", help="really move the axis")
    q.add_argument("--settle-s", type=float, default=1.0, help="time to wait for the move, s")
    q.set_defaults(func=_jog)
    q = hs.add_parser("stop", help="halt and disable every drive")
    common(q)
    q.set_defaults(func=_stop)
    q = hs.add_parser("reset-fault", help="clear drive faults (CiA 402 fault reset)")
    common(q)
    q.set_defaults(func=_reset)


@contextlib.contextmanager
def _head(args: argparse.Namespace, *, quiet: bool = False):
    """The configured CANopen head (and simulated drives for a sim head file)."""
    from fuzzytune.hardware.canopen_head import CanopenHead
    from fuzzytune.hardware.config import load_head_config

    _logging(args)
    config = load_head_config(args.head)
    with contextlib.ExitStack() as stack:
        if config.is_virtual and config.sim and config.sim.drives:
            from fuzzytune.hardware.sim_drive import SimDrives

            stack.enter_context(SimDrives.from_config(config))
            if not quiet:
                print("(simulated drives on the virtual bus)")
        head = stack.enter_context(CanopenHead(config))
        yield config, head


def _dictionaries(config) -> tuple[list[dict], list[str]]:
    """Every axis' dictionary report and all their problems (no bus)."""
    from fuzzytune.hardware.eds import check_head

    reports = check_head(config)
    problems: list[str] = []
    for r in reports:  # an EDS shared by several axes: each of its problems once
        problems += [p for p in cast(list[str], r["problems"]) if p not in problems]
    return reports, problems


def _validate(args: argparse.Namespace) -> int:
    from fuzzytune.errors import HeadError
    from fuzzytune.hardware.config import load_head_config

    _logging(args)
    path = args.head_file or args.head
    if path is None or (args.head_file and args.head and args.head_file != args.head):
        raise HeadError("head validate: give the head file once, as HEAD.toml or --head")
    if not path.is_file():
        from fuzzytune import _files

        # one line saying what is there instead (nothing, a folder, a FIFO, a device)
        _files.check_file(path, what="head file", max_bytes=1 << 62, error=HeadError)
        raise HeadError(f"{path}: head file: expected a regular file")
    try:
        config = load_head_config(path)
    except HeadError as err:
        problems = str(err).splitlines()
        reports: list[dict] = []
        sync = None
    else:
        from fuzzytune.hardware.canopen_head import sync_plan

        reports, problems = _dictionaries(config)
        problems += _bus_option_problems(config)
        sync = sync_plan(config)
    if args.json:
        doc = {"head": str(path), "ok": not problems, "axes": reports, "problems": problems}
        doc["sync"] = sync
        print(json.dumps(doc, indent=2))
    else:
        if sync is not None:
            print(f"{path}: {sync['line']}")
        for r in reports:
            print(_report_line(r))
        for line in problems:
            print(line)
    print(f"{path}: {len(problems)} problem(s)", file=sys.stderr)
    return 1 if problems else 0


def _bus_option_problems(config) -> list[str]:
    """``bus.options`` keys the interface does not take (read from python-can, no bus)."""
    from fuzzytune.errors import HeadError
    from fuzzytune.hardware.canopen_head import check_bus_options

    try:
        check_bus_options(config)
    except HeadError as err:
        return str(err).splitlines()
    return []


def _report_line(r: dict) -> str:
    """One line per axis: its dictionary and what fuzzytune does with it."""
    if r.get("problems") and "pdo_records" not in r:
        return f"{r['axis']:<5s} node {r['node_id']:3d}  {r['dictionary']}: unreadable"
    abort = r["abort_connection_option_0x6007"]
    behaviour = r["error_behaviour_0x1029"]
    records = ", ".join(
        f"{k} {v['mapping']} {v['object_type']} of {v['capacity']}"
        for k, v in r["pdo_records"].items()
    )
    return (
        f"{r['axis']:<5s} node {r['node_id']:3d}  {r['dictionary']}:"
        f" supervision {r['supervision'] or 'none'}{_timing_text(r)};"
        f" 0x6007 {'writable' if abort['writable'] else 'NOT writable'}"
        f" (EDS default {abort['default']}, set to {r['abort_connection_option']});"
        f" 0x1029 {'writable' if behaviour['writable'] else 'absent or read-only'}; {records}"
    )


def _timing_text(r: dict) -> str:
    t = r.get("supervision_timing") or {}
    if "guard_time_ms" in t:
        return f" (guard time {t['guard_time_ms']} ms x life time factor {t['life_time_factor']})"
    if "heartbeat_consumer_ms" in t:
        return f" (consumer {t['heartbeat_consumer_ms']} ms)"
    return ""


def _scan(args: argparse.Namespace) -> int:
    from fuzzytune.hardware.canopen_head import scan_nodes
    from fuzzytune.hardware.config import load_head_config

    _logging(args)
    config = load_head_config(args.head)
    with contextlib.ExitStack() as stack:
        if config.is_virtual and config.sim and config.sim.drives:
            from fuzzytune.hardware.sim_drive import SimDrives

            stack.enter_context(SimDrives.from_config(config))
            if not args.json:
                print("(simulated drives on the virtual bus)")
        found = scan_nodes(config)
    wanted = {a.node_id: name for name, a in config.axes.items()}
    ids = {row["node_id"] for row in found}
    missing = [f"{name} (node {nid})" for nid, name in wanted.items() if nid not in ids]
    wrong = [row for row in found if row.get("mismatch")]
    for row in found:
        if row["axis"] is not None:
            row["head_file"] = _identity_to_copy(row, config.axes[cast(str, row["axis"])])
    if args.json:
        print(json.dumps({"nodes": found, "missing": missing}, indent=2))
        return 1 if missing or wrong else 0
    print("node  axis   device type  vendor-ID   product     revision    serial")
    for row in found:
        axis = row["axis"] or "-"
        cells = [row[k] or "-" for k in ("device_type", "vendor_id", "product_code", "revision")]
        print(f"{row['node_id']:4d}  {axis:<5s}  " + "  ".join(f"{c:<10s}" for c in cells), end="")
        print(f"  {row['serial'] or '-'}" + ("" if row["axis"] else "  (not in the head file)"))
    for row in wrong:
        print(
            f"node {row['node_id']} ({row['axis']}): {'; '.join(cast(list[str], row['mismatch']))}"
        )
    for row in found:
        copy = row.get("head_file")
        if copy:
            keys = ", ".join(f"{k} = {v}" for k, v in cast(dict, copy).items())
            print(f"copy into [axes.{row['axis']}] of {config.source}: {keys}")
    if missing:
        print(f"missing: {', '.join(missing)}")
    return 1 if missing or wrong else 0


def _identity_to_copy(row: dict, axis) -> dict[str, str]:
    """The identity values read from a node that its axis' table does not state yet (what
    to copy into the head file; then bring-up insists on that drive). The revision is
    copied with ``revision_match = "major"`` in mind: a firmware update keeps it valid."""
    out = {}
    for key in ("vendor_id", "product_code", "revision", "serial"):
        if getattr(axis, key) is None and row.get(key) is not None:
            out[key] = cast(str, row[key])
    return out


def _logging(args: argparse.Namespace) -> None:
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )


def _info(args: argparse.Namespace) -> int:
    from fuzzytune.errors import HeadError
    from fuzzytune.hardware.config import load_head_config

    _logging(args)
    reports, problems = _dictionaries(load_head_config(args.head))  # before the bus opens
    if problems:
        raise HeadError("\n".join(problems))
    with _head(args, quiet=args.json) as (_, head):
        info = head.info()
        enc = head.read_encoders()
        info["encoders_deg"] = {a: round(v, 4) for a, v in enc.angles_deg.items()}
        info["dictionaries"] = {r["axis"]: r for r in reports}
        if args.json:
            print(json.dumps(info, indent=2))
            return 0
        print(f"head {info['name']!r}: {info['bus']}, {info['mode']}, {info['state']}")
        print(
            f"  SYNC every {info['sync_period_s'] * 1000:g} ms from"
            f" {_SYNC_TEXT.get(info['sync'], info['sync'])}"
            f" (canopen.sync = {info['sync_setting']!r})"
        )
        for r in reports:
            print(f"  {_report_line(r)}")
        for name, ax in info["axes"].items():
            ident = ax["identity"]
            print(
                f"  {name:<5s} node {ax['node_id']:3d}  {ax['device_name']}  vendor"
                f" {ident['vendor_id']} product {ident['product_code']} revision"
                f" {ident['revision']} serial {ident['serial']}"
            )
            print(f"        dictionary: {ax['object_dictionary']}")
            for kind in ("rpdo", "tpdo"):
                for cob, objs in ax[kind].items():
                    print(f"        {kind.upper()} {cob}: {', '.join(objs)}")
            print(
                f"        {ax['state']} (statusword {ax['statusword']}), error {ax['error']},"
                f" position {ax['position_deg']:.3f} deg"
            )
    return 0


_SYNC_TEXT = {"thread": "fuzzytune's cycle thread", "periodic": "python-can's bus.send_periodic"}


def _jog(args: argparse.Namespace) -> int:
    from fuzzytune.hardware.guard import SafetyGuard

    with _head(args) as (config, head):
        enc = head.read_encoders()
        guard = SafetyGuard(config, arm=args.arm)
        target = {args.axis: enc.angles_deg[args.axis] + args.delta_deg}
        if not args.arm:
            limited = guard.limit(target, enc)
            print(
                f"dry run: would move {args.axis} to {limited.target_deg[args.axis]:.3f} deg"
                + (f" ({'; '.join(limited.reasons)})" if limited.clipped else "")
            )
            return 0
        head.enable()
        limited = guard.command(head, target, enc)
        deadline = time.monotonic() + args.settle_s
        while time.monotonic() < deadline:
            time.sleep(0.01)
            enc = head.read_encoders()
            guard.check_encoders(enc, head.health())
        print(
            f"{args.axis}: target {limited.target_deg[args.axis]:.3f} deg, "
            f"encoder {enc.angles_deg[args.axis]:.3f} deg"
        )
    return 0


def _stop(args: argparse.Namespace) -> int:
    with _head(args) as (_, head):
        head.shutdown()
        print("drives halted and disabled")
    return 0


def _reset(args: argparse.Namespace) -> int:
    with _head(args) as (_, head):
        head.reset_fault()
        print("faults cleared; drives are disabled")
    return 0
