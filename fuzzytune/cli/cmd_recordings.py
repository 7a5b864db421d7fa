"""``fuzzytune recordings info|plot|list``: inspect recordings and datasets of recordings."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from fuzzytune import _files
from fuzzytune.errors import DatasetError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("recordings", help="inspect recordings (docs/recording-format.md)")
    rsub = p.add_subparsers(dest="recordings_command", metavar="ACTION", required=True)

    info = rsub.add_parser("info", help="summarise a recording")
    info.add_argument("path", help="recording folder")
    info.add_argument("--check", action="store_true", help="also load and check every frame")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.set_defaults(func=run_info)

    plot = rsub.add_parser("plot", help="draw ZNCC versus angle with the ground truth marked")
    plot.add_argument("path", help="recording folder")
    plot.add_argument(
        "--out",
        metavar="FILE",
        help="output image, a file (default: ./<folder name>-zncc.png; no suffix: .png added)",
    )
    plot.add_argument("--force", action="store_true", help="replace an existing --out file")
    plot.add_argument("--json", action="store_true", help="print the written file as JSON")
    plot.set_defaults(func=run_plot)

    ls = rsub.add_parser("list", help="list the recordings of a dataset with their split")
    ls.add_argument("path", nargs="?", help="dataset folder (default: the bundled dataset)")
    ls.add_argument("--split", choices=("train", "test"), help="only this split")
    ls.add_argument("--verify", action="store_true", help="recompute every SHA-256 checksum")
    ls.add_argument("--json", action="store_true", help="print the list as JSON")
    ls.set_defaults(func=run_list)


def _range(r: list[float] | None, fmt: str = "{:.3f}") -> str:
    if r is None:
        return "-"
    return " .. ".join("inf" if math.isinf(v) else fmt.format(v) for v in r)


def _json_safe(value: Any) -> Any:
    """Strict JSON: infinities as the strings "inf"/"-inf" (as recording.json does), NaN null."""
    if isinstance(value, float):
        if math.isnan(value):
            return None
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return value
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, str | int | bool) or value is None:
        return value
    if hasattr(value, "item"):  # numpy scalars
        return _json_safe(value.item())
    return str(value)


def run_info(args: argparse.Namespace) -> int:
    from fuzzytune.recordings.format import check_recording, read_recording  # pandas: lazily

    rec = check_recording(args.path) if args.check else read_recording(args.path)
    s = rec.summary()
    if args.json:
        print(json.dumps(_json_safe(s), indent=2, allow_nan=False))
        return 0
    scene = s["scene"]
    print(f"recording   {s['path']}")
    print(f"kind        {s['kind']} (format version {s['version']}), {s['steps']} steps")
    print(f"time        {_range(s['time_s'])} s")
    extra = f" [{scene['experiment']}]" if scene.get("experiment") else ""
    desc = f": {scene['description']}" if scene.get("description") else ""
    print(f"scene       {scene['name']}{extra}{desc}")
    print(f"head        baseline {s['baseline_m']:g} m")
    for cam in ("left", "right"):
        c = s["cameras"][cam]
        print(
            f"  {cam:5s}     f {c['f_px']:g} px, principal point ({c['cx_px']:g}, {c['cy_px']:g}) "
            f"px, {c['width_px']}x{c['height_px']} px"
        )
    print(f"theta_left  {_range(s['theta_left_deg'])} deg")
    print(f"theta_right {_range(s['theta_right_deg'])} deg")
    best = s["best_zncc"]
    at = f" (max at theta {best['theta_deg']:.3f} deg, row {best['row']})" if best else ""
    print(f"zncc        {_range(s['zncc'])}{at}")
    print(f"zncc_raw    {_range(s['zncc_raw'])}")
    print(f"depth       {_range(s['depth_m'])} m")
    print(f"clipped     {s['clipped_steps']} step(s)")
    if s["ground_truth_deg"]:
        gt = ", ".join(f"{g:.3f}" for g in s["ground_truth_deg"])
        depth = ", ".join("inf" if math.isinf(d) else f"{d:.3f}" for d in s["ground_truth_depth_m"])
        print(f"truth       theta {gt} deg" + (f", depth {depth} m" if depth else ""))
    else:
        print("truth       none recorded")
    if s["gt_columns"]:
        print(f"gt columns  {', '.join(s['gt_columns'])}")
    f = s["frames"]
    if f is None:
        print("frames      none")
    else:
        print(f"frames      {f['files']} PNG files, {f['pixel_format']}")
        for cam in ("left", "right"):
            g = f[cam]
            down = f", downsampled x{g['downsample']}" if g["downsample"] > 1 else ""
            print(
                f"  {cam:5s}     {g['content']} {g['width_px']}x{g['height_px']} px at "
                f"({g['x0_px']}, {g['y0_px']}){down}"
            )
    if args.check:
        print("check       every frame read and matches the metadata")
    return 0


def run_plot(args: argparse.Namespace) -> int:
    from fuzzytune.plots.recording import save_recording_plot
    from fuzzytune.recordings.format import read_recording

    if args.out:
        given = Path(args.out)
        # A file, never a folder (a folder would make the written name a guess): refused as
        # such, and never onto a frame or into the recording folder.
        _files.check_output(given, inputs=[args.path], force=True, what="--out", error=DatasetError)
        out = given if given.suffix else given.with_name(given.name + ".png")
    else:
        out = Path.cwd() / f"{Path(args.path).resolve().name}-zncc.png"
    _files.check_output(out, inputs=[args.path], force=args.force, what="--out", error=DatasetError)
    from fuzzytune.plots._save import check_image_path

    check_image_path(out, what="--out", error=DatasetError)  # before the recording is read
    rec = read_recording(args.path)
    # atomic (temporary file beside it, renamed): the old image or a complete new one; a
    # full disk is one line naming ``out``
    written = save_recording_plot(rec, out)
    if args.json:
        print(json.dumps({"recording": str(args.path), "file": str(written)}, indent=2))
    else:
        print(f"wrote {written}")
    return 0


def run_list(args: argparse.Namespace) -> int:
    from fuzzytune.recordings.catalog import open_dataset

    ds = open_dataset(args.path, verify=args.verify)
    if args.json:
        rows = [
            {
                "name": e.name,
                "kind": e.kind,
                "split": e.split,
                "steps": e.n_steps,
                "experiment": e.experiment,
                "scene": e.scene,
                "sha256": e.sha256,
            }
            for e in ds
            if not args.split or e.split == args.split
        ]
        doc = {"dataset": str(ds.root), "verified": bool(args.verify), "recordings": rows}
        print(json.dumps(_json_safe(doc), indent=2, allow_nan=False))
        return 0
    print(f"dataset {ds.root}: {len(ds)} recordings")
    print(f"{'name':34s} {'kind':5s} {'split':5s} {'steps':>5s}  experiment  scene")
    for e in ds:
        if args.split and e.split != args.split:
            continue
        print(
            f"{e.name:34s} {e.kind:5s} {e.split:5s} {e.n_steps:5d}  {e.experiment:10s}  {e.scene}"
        )
    if args.verify:
        print("verify  every SHA-256 matches the manifest")
    return 0
