"""``fuzzytune run``: drive the head with a frozen controller (dry run unless ``--arm``)."""

from __future__ import annotations

import argparse
import datetime
import logging
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run the vergence loop on a head (dry run unless --arm)",
        description=(
            "Close the vergence loop on a head with a frozen controller: read the encoders, "
            "grab both images, ZNCC + depth, controller, guarded command, repeat. Writes a "
            "recording (OUT/recording) and the raw CAN traffic (OUT/can.log). Without --arm "
            "nothing moves: the commands are only logged."
        ),
    )
    p.add_argument("--controller", required=True, type=Path, help="frozen controller (export)")
    p.add_argument("--head", required=True, type=Path, help="head config TOML")
    p.add_argument("--sim", metavar="SCENE", help="simulator scene for sim cameras")
    p.add_argument("--arm", action="store_true", help="really move the head")
    p.add_argument("--steps", type=int, default=50, help="maximum steps (default 50)")
    p.add_argument(
        "--out", type=Path, default=None, help="output folder (default runs/run-<UTC date-time>)"
    )
    p.add_argument(
        "--start-deg", type=float, default=None, help="start vergence of simulated drives, deg"
    )
    p.add_argument(
        "--no-can",
        action="store_true",
        help="simulated head without CAN (SimHead) instead of CANopen drives",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="log progress")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fuzzytune import frozen
    from fuzzytune.errors import HeadError
    from fuzzytune.hardware.config import load_head_config
    from fuzzytune.hardware.loop import run_head

    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if args.steps < 1:
        raise HeadError(f"--steps: expected an integer >= 1, got {args.steps}")
    out = args.out
    if out is None:
        stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%d-%H%M%S")
        out = Path("runs") / f"run-{stamp}"
    controller = frozen.load(args.controller)
    config = load_head_config(args.head)
    if not args.arm:
        print("dry run: the head will not move (add --arm to move it)")
    result = run_head(
        controller,
        config,
        out,
        scene=args.sim,
        arm=args.arm,
        max_steps=args.steps,
        start_theta_deg=args.start_deg,
        backend="sim" if args.no_can else "canopen",
    )
    print(f"{result.reason}: {result.message}")
    print(
        f"steps {result.steps}, final theta {result.final_theta_deg:.3f} deg, "
        f"lost frames {result.lost_frames}, clipped steps {result.clipped_steps}"
    )
    print(f"recording: {result.recording}")
    if result.can_log is not None:
        print(f"CAN log:   {result.can_log}")
    if result.reason == "interrupted":
        return 130
    return 0 if result.ok else 1
