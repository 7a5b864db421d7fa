"""Every notebook in notebooks/ executes top to bottom without an error (nbclient), and
every cell that draws a figure shows it (an ``image/png`` output, not ``<Figure size ...>``)."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
KERNEL = "fuzzytune-test-python"

# A cell draws when it calls a fuzzytune plot function, pyplot, or displays a saved image.
PLOTTING = re.compile(r"\bplot_\w+\(|\bplt\.(subplots|figure|plot)\(|\bImage\(")


@pytest.fixture()
def kernel_spec(tmp_path, monkeypatch):
    """A kernel spec that runs this interpreter (the venv's python), found via JUPYTER_PATH."""
    spec = tmp_path / "kernels" / KERNEL
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(
        json.dumps(
            {
                "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
                "display_name": "fuzzytune tests",
                "language": "python",
            }
        )
    )
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    return KERNEL


def test_there_are_notebooks():
    """The notebooks folder is not empty (a missing notebook is a failure, not a skip)."""
    assert NOTEBOOKS, "notebooks/*.ipynb not found"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_executes(path, kernel_spec):
    """The notebook runs in a fresh kernel, from its own folder, without an error."""
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb,
        kernel_name=kernel_spec,
        timeout=300,
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute()
    errors = [
        out
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.get("outputs", [])
        if out.get("output_type") == "error"
    ]
    assert not errors
    drawing = [
        (i, cell)
        for i, cell in enumerate(nb.cells)
        if cell.cell_type == "code" and PLOTTING.search(cell.source)
    ]
    assert drawing or path.name not in ("design.ipynb", "sweep.ipynb"), "no plotting cell found"
    blind = [
        i
        for i, cell in drawing
        if not any("image/png" in out.get("data", {}) for out in cell.get("outputs", []))
    ]
    assert not blind, f"{path.name}: plotting cells {blind} show no image (text outputs only)"
    texts = [
        out["data"]["text/plain"]
        for cell in nb.cells
        for out in cell.get("outputs", [])
        if "text/plain" in out.get("data", {}) and "image/png" not in out.get("data", {})
    ]
    assert not [s for s in texts if s.startswith("<Figure size")], "a figure printed as text"


def test_plotting_cells_are_recognised():
    """The detector finds the notebooks' plotting cells (so the image check is not vacuous)."""
    counts = {}
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        counts[path.name] = sum(
            1 for c in nb.cells if c.cell_type == "code" and PLOTTING.search(c.source)
        )
    assert counts.get("design.ipynb", 0) >= 3, counts
    assert counts.get("sweep.ipynb", 0) >= 1, counts
    assert counts.get("tuning.ipynb", 0) >= 1, counts
