"""The method sweep: tidy table, ranking, identical serial / processes / Dask, the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from fuzzytune.cli.main import main
from fuzzytune.errors import DatasetError, SpecError
from fuzzytune.evaluation.metrics import TIMING_COLUMNS
from fuzzytune.evaluation.replay import SweepTable
from fuzzytune.evaluation.sweep import load_tables, summarize, sweep
from fuzzytune.recordings.catalog import write_manifest
from fuzzytune.recordings.format import RecordingWriter

PAPER = "rulebases/vergence-paper.toml"
F_PX = 300.0
BASELINE_M = 0.1


def _curve(th, gt):
    return 0.5 + 0.42 * np.exp(-((th - gt) ** 2) / 0.8) + 0.03 * np.cos(7 * (th - gt))


def _tables():
    th = np.round(np.arange(0.0, 12.0001, 0.1), 10)
    out = []
    for name, gt in (("near", 6.0), ("mid", 3.0), ("far", 1.0)):
        out.append(
            SweepTable.from_arrays(
                th,
                _curve(th, gt),
                recording_id=name,
                f_px=F_PX,
                baseline_m=BASELINE_M,
                ground_truth_deg=[gt],
                disparity_px=2 * F_PX * np.tan(np.radians(gt - th)),
                split="test" if name != "far" else "train",
            )
        )
    return out


def _write_dataset(root):
    th = np.round(np.arange(0.0, 8.0001, 0.1), 10)
    split = {}
    for name, gt in (("person-1m", 2.86), ("box", 4.0), ("wall", 1.5)):
        cam = {"f_px": F_PX, "cx_px": 79.5, "cy_px": 59.5, "width_px": 160, "height_px": 120}
        meta = {
            "kind": "sweep",
            "head": {"baseline_m": BASELINE_M, "cameras": {"left": cam, "right": dict(cam)}},
            "scene": {"name": name},
            "ground_truth": {"theta_deg": [gt]},
        }
        with RecordingWriter(root / name, meta, extra_columns=("disparity_px",)) as w:
            for i, a in enumerate(th):
                z = float(_curve(a, gt))
                w.write_step(
                    {
                        "step": i,
                        "time_s": 0.05 * i,
                        "theta_left_deg": float(a),
                        "theta_right_deg": float(a),
                        "clipped": False,
                        "zncc": z,
                        "zncc_raw": 2 * z - 1,
                        "depth_m": math.inf
                        if a == 0
                        else BASELINE_M / (2 * math.tan(math.radians(a))),
                        "disparity_px": 2 * F_PX * math.tan(math.radians(gt - a)),
                    }
                )
        split[name] = "train" if name == "wall" else "test"
    write_manifest(root, split)
    return root


def _comparable(df):
    return df.drop(columns=list(TIMING_COLUMNS))


def test_sweep_table_is_tidy_and_ranked():
    """A row per episode with the documented columns; oracle and disparity rank first."""
    df = sweep(
        PAPER,
        _tables(),
        aggregations=["sum", "max"],
        defuzzifications=["centroid", "mom"],
        starts=8,
        scheduler="serial",
        progress=False,
    )
    assert len(df) == (4 + 3) * 3 * 8
    for col in (
        "controller",
        "aggregation",
        "defuzzification",
        "recording",
        "split",
        "start_deg",
        "iters_1px",
        "success",
        "final_error_px",
        "compute_s_per_step",
    ):
        assert col in df
    assert df["start_index"].max() == 7
    # every controller saw the same starts
    starts = df.groupby(["controller", "aggregation", "defuzzification"])["start_deg"]
    assert starts.apply(lambda s: tuple(np.round(s, 12))).nunique() == 1
    ranking = summarize(df)
    assert set(ranking["label"][:2]) == {"oracle", "disparity"}
    assert list(ranking["rank"]) == list(range(1, 8))
    assert set(ranking["label"]) >= {"fuzzy sum/centroid", "fuzzy max/mom", "hillclimb"}
    disp = ranking.set_index("label").loc["disparity"]
    assert disp["success_rate"] == 1.0 and disp["iters_1px_median"] == 1.0


def test_serial_processes_and_dask_agree():
    """The same table, timings aside, serially, on local processes and on a Dask cluster."""
    from distributed import Client, LocalCluster

    kw = dict(
        aggregations=["sum", "probor"],
        defuzzifications=["centroid", "bisector"],
        starts=5,
        seed=11,
        progress=False,
    )
    serial = sweep(PAPER, _tables(), scheduler="serial", **kw)
    procs = sweep(PAPER, _tables(), scheduler="processes", **kw)
    pd.testing.assert_frame_equal(_comparable(serial), _comparable(procs))
    with (
        LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        dask_df = sweep(PAPER, _tables(), scheduler=client, **kw)
    pd.testing.assert_frame_equal(_comparable(serial), _comparable(dask_df))


def test_recording_folders_split_and_errors(tmp_path):
    """Folders of recordings are found, their split read from split.toml; errors are clear."""
    root = _write_dataset(tmp_path / "ds")
    tables = load_tables([root])
    assert {t.recording_id: t.split for t in tables} == {
        "box": "test",
        "person-1m": "test",
        "wall": "train",
    }
    assert all(t.has_disparity for t in tables)
    df = sweep(None, [root], split="test", starts=4, scheduler="serial", progress=False)
    assert set(df["recording"]) == {"box", "person-1m"} and set(df["split"]) == {"test"}
    assert set(df["controller"]) == {"hillclimb", "disparity", "oracle"}
    with pytest.raises(SpecError, match="known: max, sum, min, probor"):
        sweep(PAPER, [root], aggregations=["mean"], progress=False)
    with pytest.raises(DatasetError, match="not a recording folder"):
        sweep(PAPER, [tmp_path / "empty-missing"], progress=False)


def test_cli_writes_table_ranking_and_plots(tmp_path, capsys):
    """`fuzzytune sweep` writes the table, prints the ranking and draws both plots."""
    root = _write_dataset(tmp_path / "ds")
    out = tmp_path / "out"
    args = [
        "sweep",
        PAPER,
        "--recordings",
        str(root),
        "--starts",
        "4",
        "--aggregation",
        "sum",
        "max",
        "--defuzzification",
        "centroid,lom",
        "--out",
        str(out),
        "--quiet",
        "--scheduler",
        "serial",
    ]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "fuzzy sum/centroid" in text and "oracle" in text and "rank" in text
    df = pd.read_csv(out / "episodes.csv")
    assert len(df) == (4 + 3) * 3 * 4
    assert (out / "heatmap.png").stat().st_size > 0 and (out / "scenes.png").stat().st_size > 0
    assert (
        main(
            [
                *args[:-2],
                "--scheduler",
                "serial",
                "--json",
                "--format",
                "parquet",
                "--no-plots",
                "--split",
                "test",
            ]
        )
        == 0
    )
    doc = json.loads(capsys.readouterr().out)
    assert doc["recordings"] == ["box", "person-1m"] and doc["ranking"][0]["rank"] == 1
    assert pd.read_parquet(out / "episodes.parquet").shape[0] == (4 + 3) * 2 * 4
    assert main(["sweep", PAPER, "--recordings", str(root), "--aggregation", "mean"]) == 2
    err = capsys.readouterr().err
    assert "unknown aggregation 'mean'" in err and len(err.strip().splitlines()) == 1
