"""``fuzzytune head scan|info|jog|stop|reset-fault``: bring-up commands for the CAN head."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import time
from pathlib import Path
from typing import cast


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("head", help="bring-up of the CAN head (scan, info, jog, stop, reset)")
    hs = p.add_subparsers(dest="head_command", metavar="ACTION", required=True)

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--head", required=True, type=Path, help="head config TOML")
        q.add_argument("-v", "--verbose", action="store_true", help="log progress")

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
    if missing:
        print(f"missing: {', '.join(missing)}")
    return 1 if missing or wrong else 0


def _logging(args: argparse.Namespace) -> None:
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )


def _info(args: argparse.Namespace) -> int:
    with _head(args, quiet=args.json) as (_, head):
        info = head.info()
        enc = head.read_encoders()
        info["encoders_deg"] = {a: round(v, 4) for a, v in enc.angles_deg.items()}
        if args.json:
            print(json.dumps(info, indent=2))
            return 0
        print(f"head {info['name']!r}: {info['bus']}, {info['mode']}, {info['state']}")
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
