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
            "recording (OUT/recording) and the raw CAN traffic (OUT/can.log, or --can-log). "
            "Without --arm nothing moves: the commands are only logged."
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
        "--can-log",
        type=Path,
        default=None,
        metavar="FILE",
        help="raw CAN log: .log (candump) or .asc (Vector) survive a kill; .blf (binary) is "
        "complete only after a clean stop (default OUT/can.log)",
    )
    p.add_argument(
        "--no-can",
        action="store_true",
        help="simulated head without CAN (SimHead) instead of CANopen drives",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="log progress")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import math

    from fuzzytune import frozen
    from fuzzytune._files import check_output
    from fuzzytune.errors import HeadError
    from fuzzytune.hardware.config import VERGENCE_AXES, load_head_config
    from fuzzytune.hardware.loop import LOG_SUFFIXES, run_head
    from fuzzytune.sim import head_cameras  # noqa: F401 - registers cameras.source = "sim"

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
    check_output(
        out,
        inputs=[args.controller, args.head],
        force=False,
        what="--out",
        folder=True,
        error=HeadError,
    )
    # A symbolic link planted at OUT/recording (or OUT/can.log) is never written through:
    # the recording folder would land wherever it points.
    for place in (out / "recording", out / "can.log"):
        if place.is_symlink():
            raise HeadError(
                f"{place}: --out: is a symbolic link; run never writes through one (remove it "
                "or choose another --out)"
            )
    if args.can_log is not None:
        if args.can_log.suffix.lower() not in LOG_SUFFIXES:
            raise HeadError(
                f"{args.can_log}: --can-log: expected a {', '.join(LOG_SUFFIXES)} file,"
                f" got {args.can_log.suffix or 'no suffix'!r}"
            )
        check_output(
            args.can_log,
            inputs=[args.controller, args.head],
            force=False,
            what="--can-log",
            error=HeadError,
        )
    controller = frozen.load(args.controller)
    config = load_head_config(args.head)
    if args.start_deg is not None:
        low = max(config.axes[a].floor_deg for a in VERGENCE_AXES)
        high = min(config.axes[a].max_deg for a in VERGENCE_AXES)
        if not (math.isfinite(args.start_deg) and low <= args.start_deg <= high):
            raise HeadError(
                f"--start-deg: expected a vergence angle in [{low:g}, {high:g}] deg"
                f" (axes.left/right limits of {config.source}), got {args.start_deg!r}"
            )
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
        can_log=args.can_log,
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
