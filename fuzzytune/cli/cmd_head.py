"""``fuzzytune head scan|info|jog|stop|reset-fault``: bring-up commands for the CAN head."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import time
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("head", help="bring-up of the CAN head (scan, info, jog, stop, reset)")
    hs = p.add_subparsers(dest="head_command", metavar="ACTION", required=True)

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--head", required=True, type=Path, help="head config TOML")
        q.add_argument("-v", "--verbose", action="store_true", help="log progress")

    q = hs.add_parser("scan", help="list the node ids answering on the bus")
    common(q)
    q.set_defaults(func=_scan)
    q = hs.add_parser("info", help="drive identity, state, fault and position of every axis")
    common(q)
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
def _head(args: argparse.Namespace):
    """The configured CANopen head (and simulated drives for a sim head file)."""
    from fuzzytune.hardware.canopen_head import CanopenHead
    from fuzzytune.hardware.config import load_head_config

    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    config = load_head_config(args.head)
    with contextlib.ExitStack() as stack:
        if config.is_virtual and config.sim and config.sim.drives:
            from fuzzytune.hardware.sim_drive import SimDrives

            stack.enter_context(SimDrives.from_config(config))
            print("(simulated drives on the virtual bus)")
        head = stack.enter_context(CanopenHead(config))
        yield config, head


def _scan(args: argparse.Namespace) -> int:
    from fuzzytune.hardware.canopen_head import scan
    from fuzzytune.hardware.config import load_head_config

    config = load_head_config(args.head)
    with contextlib.ExitStack() as stack:
        if config.is_virtual and config.sim and config.sim.drives:
            from fuzzytune.hardware.sim_drive import SimDrives

            stack.enter_context(SimDrives.from_config(config))
            print("(simulated drives on the virtual bus)")
        found = scan(config)
    wanted = {a.node_id: name for name, a in config.axes.items()}
    for nid in found:
        print(f"node {nid:3d}  {wanted.get(nid, '(not in the head config)')}")
    missing = [f"{name} (node {nid})" for nid, name in wanted.items() if nid not in found]
    if missing:
        print(f"missing: {', '.join(missing)}")
        return 1
    return 0


def _info(args: argparse.Namespace) -> int:
    with _head(args) as (_, head):
        print(json.dumps(head.info(), indent=2))
        enc = head.read_encoders()
        print("encoders:", ", ".join(f"{a} {v:.3f} deg" for a, v in enc.angles_deg.items()))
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
