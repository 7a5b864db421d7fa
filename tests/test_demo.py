"""``fuzzytune demo --quick`` runs the whole workflow end to end and writes a real report.

The report is checked the way a reader meets it: parsed as HTML, every image and link must
resolve offline inside the output folder (relative paths only, nothing absolute), every
image has alt text and a caption, the tables agree with each other (the same episodes), and
the console shows every stage numbered. Where a headless Chromium is installed the page is
also rendered to a screenshot.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import shutil
import subprocess
import warnings
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

import pandas as pd
import pytest

from fuzzytune.cli.main import main
from fuzzytune.demo import BASELINE_NAMES, controller_name, stage_names
from fuzzytune.demo_apps import APP_STAGES


class _Report(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.images: list[dict[str, str | None]] = []
        self.links: list[str] = []
        self.tables: list[list[list[str]]] = []
        self.headings: list[str] = []
        self.captions = 0
        self._in: str | None = None
        self._row: list[str] | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a)
        elif tag == "a":
            self.links.append(a.get("href") or "")
        elif tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []
        elif tag in ("h2", "h3"):
            self._in = tag
            self.headings.append("")
        elif tag == "figcaption":
            self.captions += 1

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[-1].append(self._row)
            self._row = None
        elif tag in ("h2", "h3"):
            self._in = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)
        if self._in:
            self.headings[-1] += data.strip()


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        assert main(["demo", "--quick", "--quiet", "--out", str(out)]) == 0
    return out, stdout.getvalue(), stderr.getvalue()


@pytest.fixture(scope="module")
def demo_out(demo_run):
    return demo_run[0]


@pytest.fixture(scope="module")
def report(demo_out):
    parser = _Report()
    parser.feed((demo_out / "index.html").read_text(encoding="utf-8"))
    return parser


def _table(report: _Report, first_header: str, second_header: str | None = None):
    for rows in report.tables:
        if (
            rows
            and rows[0][0] == first_header
            and (second_header is None or rows[0][1] == second_header)
        ):
            return pd.DataFrame(rows[1:], columns=rows[0])
    raise AssertionError(f"no table starting with {first_header!r}")


def test_report_has_every_section_table_and_picture(report, demo_out):
    """index.html has the workflow sections, their tables and existing PNG plots."""
    for section in (
        "Files made",
        "Validation",
        "Method sweep",
        "Tuning",
        "Train and test",
        "Frozen controller",
        "Closed loop",
        "Timings",
    ):
        assert any(section in h for h in report.headings), section
    assert len(report.tables) >= 5
    assert len(report.images) >= 12
    for img in report.images:
        path = demo_out / str(img["src"])
        assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", img


def test_every_image_and_link_resolves_offline(report, demo_out):
    """Relative paths only; each one names a file (or folder) inside the output folder."""
    targets = [str(i["src"]) for i in report.images] + report.links
    assert len(report.links) >= 25
    root = demo_out.resolve()
    for target in targets:
        url = urlparse(target)
        assert not url.scheme and not url.netloc, f"not offline: {target}"
        assert not target.startswith("/"), f"absolute: {target}"
        path = (demo_out / unquote(url.path)).resolve()
        assert path.exists(), f"dangling: {target}"
        assert path == root or root in path.parents, f"outside the output folder: {target}"


def test_no_absolute_machine_path_in_the_report(demo_out):
    """The page names files relative to itself: no home, tmp or checkout path in it."""
    text = (demo_out / "index.html").read_text(encoding="utf-8")
    for absolute in {str(demo_out.resolve()), str(Path.cwd()), str(Path.home()), "/tmp/"}:
        assert absolute not in text, absolute
    assert not re.search(r"(href|src)='/", text)


def test_every_image_has_alt_text_and_a_caption(report):
    """Images carry alt text (a sentence, not the file name) and a caption."""
    for img in report.images:
        alt = str(img.get("alt") or "")
        assert len(alt.split()) >= 4 and not alt.endswith(".png"), img
    assert report.captions == len(report.images)


def test_one_name_and_one_episode_count_and_consistent_tables(report, demo_out):
    """Every controller has one name; every row counts the same episodes; the test rows of
    the train/test table repeat the sweep's numbers for the same controllers."""
    ranking = _table(report, "rank", "controller").set_index("controller")
    compare = _table(report, "controller", "split")
    assert ranking["episodes"].nunique() == 1
    assert compare[compare.split == "test"]["episodes"].nunique() == 1
    assert compare[compare.split == "test"]["episodes"].iloc[0] == ranking["episodes"].iloc[0]
    names = set(ranking.index) | set(compare["controller"])
    assert set(BASELINE_NAMES.values()) <= set(ranking.index)
    assert not {"hillclimb", "ref5-hillclimb", "untuned", "tuned"} & names
    paper = controller_name("fuzzy", "sum", "centroid", design="vergence-paper")
    assert paper in ranking.index and paper in set(compare["controller"])
    shared = [c for c in compare[compare.split == "test"]["controller"] if c in ranking.index]
    assert len(shared) >= 4
    for name in shared:
        row = compare[(compare.controller == name) & (compare.split == "test")].iloc[0]
        for col in ("success_rate", "iters_1px_median", "final_error_px_median"):
            assert row[col] == ranking.loc[name, col], (name, col)
    for run in json.loads((demo_out / "summary.json").read_text())["runs"]:
        assert run["controller"] in set(compare["controller"])


def test_console_numbers_every_stage_and_says_notes_once(demo_run):
    """[k/N] for all N stages (the second design's too), each with its own time; the
    engine's empty-aggregate note is not repeated per method pair on the console."""
    _, out, err = demo_run
    plan = stage_names(["paper", "disparity", "transfer"])
    for k, name in enumerate(plan, 1):
        assert re.search(rf"^\[{k}/{len(plan)} +[0-9.]+ s\] {name}: ", out, re.M), name
    for k, name in enumerate(APP_STAGES, 1):  # beyond the head: a log and two plants
        assert re.search(rf"^\[apps {k}/{len(APP_STAGES)} +[0-9.]+ s\] {name}$", out, re.M), name
    assert len(re.findall(r"^ +done in +[0-9.]+ s: ", out, re.M)) == len(plan) + len(APP_STAGES)
    assert "empty aggregate" not in err
    assert out.count("empty aggregate") <= 2  # a summary line, not one per pair


def test_the_other_controllers_have_their_held_out_tables(demo_out):
    """auto-MPG next to linear regression, the tank next to its PID, the car's return."""
    mpg = pd.read_csv(demo_out / "apps" / "auto-mpg.csv")
    assert {"auto-mpg untuned", "auto-mpg tuned", "linear regression"} <= set(mpg.controller)
    assert set(mpg.split) == {"train", "test"} and mpg.rmse.map(math.isfinite).all()
    tank = pd.read_csv(demo_out / "apps" / "tank.csv")
    assert {"tank tuned", "PID (tuned)"} <= set(tank.controller)
    car = pd.read_csv(demo_out / "apps" / "mountain-car.csv")
    assert math.isfinite(car["return"].iloc[0])


def test_sweep_ranking_covers_20_combinations_and_baselines(demo_out):
    """The ranking holds the 4 x 5 combinations and the three baselines, numbers finite."""
    ranking = pd.read_csv(demo_out / "sweep" / "ranking.csv")
    fuzzy = ranking[ranking.controller.str.startswith("vergence-paper ")]
    assert len(fuzzy) == 20
    assert set(BASELINE_NAMES.values()) <= set(ranking.controller)
    assert ranking.success_rate.between(0, 1).all()
    assert ranking.final_error_px_median.map(math.isfinite).all()


def test_episode_tables_read_back_cleanly(demo_out):
    """episodes.csv reads without a pandas DtypeWarning and with one type per column."""
    for path in (demo_out / "sweep" / "episodes.csv", demo_out / "compare" / "episodes.csv"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            df = pd.read_csv(path, low_memory=True)
        assert df["aggregation"].map(type).nunique() == 1, path
        assert set(df.loc[df.controller != "fuzzy", "aggregation"]) == {"-"}


def test_tuned_rule_files_exports_and_runs_are_written(demo_out):
    """Both designs: the tuned rule file loads, the artifact verifies, the run left its logs."""
    import fuzzytune
    from fuzzytune.frozen import load
    from fuzzytune.recordings.format import read_recording

    summary = json.loads((demo_out / "summary.json").read_text())
    assert [e["design"] for e in summary["exports"]] == ["paper", "disparity", "transfer"]
    inputs = {
        "paper": ("zncc", "depth"),
        "disparity": ("disparity_px",),
        "transfer": ("disparity_deg", "match_confidence", "target_jump_deg"),
    }
    for export, run in zip(summary["exports"], summary["runs"]):
        design = export["design"]
        assert (
            fuzzytune.load_rulebase(demo_out / design / "tuned.toml").input_names
            == (inputs[design])
        )
        assert load(demo_out / export["artifact"]).input_names == inputs[design]
        assert export["stated_max_error_deg"] <= export["bound_deg"]
        assert re.fullmatch(r"[0-9a-f]{64}", export["content_sha256"])
        assert run["steps"] >= 1 and math.isfinite(run["final_theta_deg"])
        rec = read_recording(demo_out / run["recording"])
        assert len(rec.steps) == run["steps"]
        assert (demo_out / run["can_log"]).stat().st_size > 0
    disparity_run = summary["runs"][1]
    assert disparity_run["final_error_deg"] < 0.2, disparity_run
    transfer_run = summary["runs"][2]
    assert transfer_run["final_error_deg"] < 0.2, transfer_run


CHROMIUM = next(
    (p for p in ("/usr/bin/chromium", "/usr/bin/chromium-browser") if os.access(p, os.X_OK)),
    None,
)


@pytest.mark.skipif(CHROMIUM is None, reason="no headless browser (/usr/bin/chromium) here")
def test_report_renders_in_a_headless_browser(demo_out, tmp_path):
    """Chromium renders the page offline (network off) to a full-size, non-blank screenshot."""
    from PIL import Image

    shot = tmp_path / "report.png"
    proc = subprocess.run(
        [
            str(CHROMIUM),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--hide-scrollbars",
            "--window-size=1280,4000",
            f"--screenshot={shot}",
            (demo_out / "index.html").resolve().as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0 and shot.is_file(), proc.stderr[-500:]
    with Image.open(shot) as img:
        assert img.size == (1280, 4000)
        colours = img.convert("L").getextrema()
    assert colours[0] < 100 and colours[1] > 200, "a blank page"
    shutil.rmtree(tmp_path, ignore_errors=True)
