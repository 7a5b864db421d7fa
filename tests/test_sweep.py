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
from fuzzytune.evaluation.replay import ReplayConfig, SweepTable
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
    with LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        # by address first, with no other client alive (as `fuzzytune sweep --scheduler`)
        by_address = sweep(PAPER, _tables(), scheduler=cluster.scheduler_address, **kw)
        with Client(cluster) as client:
            dask_df = sweep(PAPER, _tables(), scheduler=client, **kw)
    pd.testing.assert_frame_equal(_comparable(serial), _comparable(dask_df))
    pd.testing.assert_frame_equal(_comparable(serial), _comparable(by_address))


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
    # one folder and one method name need no list
    one = sweep(
        PAPER,
        str(root),
        aggregations="sum",
        defuzzifications="centroid",
        baselines=False,
        starts=2,
        scheduler="serial",
        progress=False,
    )
    assert set(one["aggregation"]) == {"sum"} and set(one["recording"]) == {
        "box",
        "person-1m",
        "wall",
    }
    with pytest.raises(SpecError, match="no defuzzification method given"):
        sweep(PAPER, [root], defuzzifications=[], progress=False)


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


def test_plots_from_a_sweep_table():
    """The heatmap has the 4 x 5 grid with the table's values; curves one panel per scene."""
    from fuzzytune.errors import FuzzytuneError
    from fuzzytune.plots.sweep import plot_method_heatmap, plot_scene_curves

    tables = _tables()
    df = sweep(
        PAPER, tables, defuzzifications=["centroid"], starts=4, scheduler="serial", progress=False
    )
    fig = plot_method_heatmap(df)
    grid = fig.axes[1].images[0].get_array()
    assert grid.shape == (4, 5)
    want = df[(df.aggregation == "sum") & (df.defuzzification == "centroid")]["success"].mean()
    assert grid[1, 0] == pytest.approx(want)  # row "sum", column "centroid"
    assert np.isnan(np.ma.filled(grid[:, 1:].astype(float), np.nan)).all()  # no data
    curves = {t.recording_id: (t.theta_deg, t.zncc) for t in tables}
    fig2 = plot_scene_curves(df, curves)
    assert sum(ax.get_visible() for ax in fig2.axes) == 3
    with pytest.raises(FuzzytuneError, match="no fuzzy"):
        plot_method_heatmap(df[df.controller != "fuzzy"])
    import matplotlib.pyplot as plt

    plt.close("all")


def test_disparity_input_rule_base_skips_sweeps_without_disparity():
    """A rule base fed by the disparity runs only on sweeps that measured it."""
    import dataclasses

    from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable

    d_in = Variable(
        "disparity_px",
        (-100.0, 100.0),
        terms=(
            Term("neg", "trap", {"a": -100.0, "b": -100.0, "c": -2.0, "d": 0.0}),
            Term("pos", "trap", {"a": 0.0, "b": 2.0, "c": 100.0, "d": 100.0}),
        ),
    )
    out = Variable(
        "step",
        (-5.0, 5.0),
        terms=(
            Term("V", "tri", {"a": -5.0, "b": -2.5, "c": 0.0}),
            Term("D", "tri", {"a": 0.0, "b": 2.5, "c": 5.0}),
        ),
        default=0.0,
    )
    rules = (
        Rule(Is("disparity_px", "pos"), (("step", "V"),)),
        Rule(Is("disparity_px", "neg"), (("step", "D"),)),
    )
    rb = RuleBase("disp", (d_in,), (out,), rules, Methods(aggregation="max"))
    with_d, without = _tables()[:2]
    without = dataclasses.replace(without, disparity_px=np.full(without.n, np.nan))
    df = sweep(
        rb,
        [with_d, without],
        aggregations=["max"],
        defuzzifications=["centroid"],
        baselines=False,
        starts=3,
        scheduler="serial",
        progress=False,
    )
    assert set(df["recording"]) == {with_d.recording_id}
    assert (df["final_error_px"] < 20).all()


def test_bad_scheduler_and_bad_rule_base_fail_before_any_work(tmp_path, capsys):
    """A malformed scheduler or a rule base with an unknown feature: one line, at once."""
    from fuzzytune.errors import FuzzytuneError
    from fuzzytune.evaluation._parallel import check_scheduler

    for bad in ("bogus", "tcp://host", "http://h:1", 3):
        with pytest.raises(FuzzytuneError, match="scheduler"):
            check_scheduler(bad)
    for good in (None, "serial", "processes", "tcp://h:8786", "h:8786", "inproc://x/1/2"):
        check_scheduler(good)
    with pytest.raises(FuzzytuneError, match="not a Dask address"):
        sweep(PAPER, _tables(), starts=2, scheduler="bogus", progress=False)
    # the unknown input is reported from this process with its file, even for processes
    bad_rb = tmp_path / "fan.toml"
    bad_rb.write_text(open("rulebases/fan-mixed.toml").read())
    with pytest.raises(SpecError) as err:
        sweep(bad_rb, _tables(), starts=2, scheduler="processes", progress=False)
    assert str(err.value).startswith(str(bad_rb)) and "not a controller feature" in str(err.value)
    with pytest.raises(SpecError, match="hillclimb controller: unknown option.*'step'"):
        sweep(None, _tables(), baselines={"hillclimb": {"step": 1.0}}, progress=False)
    with pytest.raises(SpecError, match="hillclimb options: .*initial_step_deg > 0"):
        sweep(None, _tables(), baselines={"hillclimb": {"initial_step_deg": -1}}, progress=False)
    with pytest.raises(SpecError, match="fuzzy controller: unknown option"):
        sweep(PAPER, _tables(), controller_options={"featuremap": {}}, progress=False)
    out = tmp_path / "out-file"
    out.write_text("a file, not a folder")
    args = ["sweep", PAPER, "--recordings", str(_write_dataset(tmp_path / "ds"))]
    assert main([*args, "--out", str(out / "x"), "--quiet"]) == 2
    msg = capsys.readouterr().err.strip()
    assert "cannot create the output folder" in msg and len(msg.splitlines()) == 1


def test_engine_default_warnings_are_folded_per_combination(caplog):
    """min aggregation leaves empty aggregates: one warning naming the combination."""
    import logging

    with caplog.at_level(logging.WARNING):
        df = sweep(
            PAPER,
            _tables(),
            aggregations=["min", "sum"],
            defuzzifications=["centroid"],
            baselines=False,
            starts=3,
            scheduler="serial",
            progress=False,
        )
    msgs = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    folded = [m for m in msgs if m.startswith("fuzzy:min/centroid:")]
    assert len(folded) == 1 and "declared default" in folded[0]
    assert not [m for m in msgs if m.startswith("output 'step'")]  # the engine's own line
    assert not any(m.startswith("fuzzy:sum/centroid:") for m in msgs)
    assert len(df) == 2 * 3 * 3


def test_split_that_cannot_be_resolved_is_one_line_naming_what_is_missing(tmp_path, capsys):
    """--split on folders without manifest / split.toml, or an unknown split name: one line."""
    import shutil

    root = _write_dataset(tmp_path / "ds")
    bare = tmp_path / "bare"
    shutil.copytree(root / "box", bare / "box")  # a recording without its dataset
    base = ["sweep", PAPER, "--starts", "2", "--no-plots", "--quiet", "--out", str(tmp_path / "o")]
    cases = [
        (["--recordings", str(bare), "--split", "test"], f"no manifest.json in {bare}"),
        (["--recordings", str(root), "--split", "dev"], "unknown split 'dev'; known: train, test"),
    ]
    nosplit = tmp_path / "nosplit"
    shutil.copytree(root, nosplit)
    (nosplit / "split.toml").unlink()
    # a dataset (it has a manifest) whose split file is gone: the catalog names the file
    cases.append(
        (
            ["--recordings", str(nosplit / "box"), "--split", "test"],
            f"{nosplit / 'split.toml'}: missing split file",
        )
    )
    for extra, message in cases:
        assert main([*base, *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, err
    with pytest.raises(DatasetError, match=r"no sweep recording in split 'train' \(splits found"):
        load_tables([root / "box", root / "person-1m"], split="train")


def test_cli_lookup_linear_is_the_apis(tmp_path, capsys):
    """--lookup linear reaches the replay: the CLI's table equals sweep(config=linear), and
    differs from nearest."""
    root = _write_dataset(tmp_path / "ds")
    out = tmp_path / "out"
    argv = ["sweep", PAPER, "--recordings", str(root), "--starts", "3", "--aggregation", "sum"]
    argv += ["--defuzzification", "centroid", "--out", str(out), "--quiet", "--no-plots"]
    assert main([*argv, "--scheduler", "serial", "--lookup", "linear"]) == 0
    capsys.readouterr()
    cli = pd.read_csv(out / "episodes.csv")
    api = sweep(
        PAPER,
        [root],
        aggregations="sum",
        defuzzifications="centroid",
        starts=3,
        scheduler="serial",
        progress=False,
        config=ReplayConfig(lookup="linear"),
    )
    nearest = sweep(
        PAPER,
        [root],
        aggregations="sum",
        defuzzifications="centroid",
        starts=3,
        scheduler="serial",
        progress=False,
        config=ReplayConfig(lookup="nearest"),
    )
    cols = ["recording", "controller", "start_index", "start_deg", "final_deg", "steps"]
    cols = [c for c in cols if c in api.columns]
    pd.testing.assert_frame_equal(
        cli[cols].reset_index(drop=True), api[cols].reset_index(drop=True), check_dtype=False
    )
    assert not np.allclose(api["final_deg"], nearest["final_deg"])
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--lookup", "cubic"])
    assert exc.value.code == 2
    assert "invalid choice: 'cubic'" in capsys.readouterr().err


def test_equal_default_warnings_share_one_line(caplog):
    """Issue 12: every min pair empty everywhere gave one line each; now one line for all."""
    import logging

    with caplog.at_level(logging.WARNING):
        sweep(
            PAPER,
            _tables(),
            aggregations=["min"],
            defuzzifications=["centroid", "bisector", "mom"],
            baselines=False,
            starts=3,
            scheduler="serial",
            progress=False,
        )
    folded = [r.getMessage() for r in caplog.records if "declared default" in r.getMessage()]
    assert len(folded) == 1, folded
    line = folded[0]
    for pair in ("fuzzy:min/centroid", "fuzzy:min/bisector", "fuzzy:min/mom"):
        assert pair in line
    assert " each had an empty aggregate" in line


def test_cli_episodes_csv_reads_without_dtype_warning(tmp_path, capsys):
    """Issue 12: baselines' empty method cells mixed types in episodes.csv; now '-'."""
    import warnings

    root = _write_dataset(tmp_path / "ds")
    out = tmp_path / "out"
    argv = ["sweep", PAPER, "--recordings", str(root), "--starts", "2", "--aggregation", "sum"]
    argv += ["--defuzzification", "centroid", "--out", str(out), "--quiet", "--no-plots"]
    assert main([*argv, "--scheduler", "serial"]) == 0
    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        df = pd.read_csv(out / "episodes.csv", low_memory=True)
    assert set(df.loc[df.controller != "fuzzy", "aggregation"]) == {"-"}
    assert set(df.loc[df.controller == "fuzzy", "aggregation"]) == {"sum"}
