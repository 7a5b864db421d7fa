"""``fuzzytune demo --quick`` runs the whole workflow end to end and writes a real report."""

from __future__ import annotations

import json
import math
import re
from html.parser import HTMLParser

import pandas as pd
import pytest

from fuzzytune.cli.main import main


class _Report(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.tables = 0
        self.headings: list[str] = []
        self._in_h2 = False

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs)["src"])
        elif tag == "table":
            self.tables += 1
        elif tag == "h2":
            self._in_h2 = True

    def handle_endtag(self, tag):
        if tag == "h2":
            self._in_h2 = False

    def handle_data(self, data):
        if self._in_h2:
            self.headings.append(data.strip())


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--quick", "--quiet", "--out", str(out)]) == 0
    return out


def test_report_has_every_section_table_and_picture(demo_out):
    """index.html has the five workflow sections, their tables and existing PNG plots."""
    parser = _Report()
    parser.feed((demo_out / "index.html").read_text(encoding="utf-8"))
    for section in ("Validation", "Method sweep", "Tuning", "Frozen controller", "Closed loop"):
        assert any(section in h for h in parser.headings), section
    assert parser.tables >= 5
    assert len(parser.images) >= 8
    for src in parser.images:
        path = demo_out / src
        assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", src


def test_sweep_ranking_covers_20_combinations_and_baselines(demo_out):
    """The ranking holds the 4 x 5 combinations and the three baselines, numbers finite."""
    ranking = pd.read_csv(demo_out / "sweep" / "ranking.csv")
    fuzzy = ranking[ranking.controller == "fuzzy"]
    assert len(fuzzy[["aggregation", "defuzzification"]].drop_duplicates()) == 20
    assert {"hillclimb", "disparity", "oracle"} <= set(ranking.controller)
    assert ranking.success_rate.between(0, 1).all()
    assert ranking.final_error_px_median.map(math.isfinite).all()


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
