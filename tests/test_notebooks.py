"""Every notebook runs top to bottom in quick mode (UWMANIP_QUICK=1) and is committed with its outputs."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))
QUICK_LIMIT_S = 180


def test_the_three_notebooks_exist():
    assert [p.name for p in NOTEBOOKS] == ["01_paper_reproduction.ipynb", "02_rl_vs_controllers.ipynb",
                                           "03_robustness.ipynb"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_with_outputs(path):
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.outputs for c in code), "every code cell of a committed notebook has its output"
    assert not any(o.output_type == "error" for c in code for o in c.outputs)
    assert any("image/png" in o.get("data", {}) for c in code for o in c.outputs), "a notebook shows figures"
    first = "".join(code[0].outputs[0].get("text", ""))
    assert "full mode" in first, "the committed outputs come from a full (not quick) run"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_runs_in_quick_mode(path, monkeypatch):
    monkeypatch.setenv("UWMANIP_QUICK", "1")
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs = []
    # raises on any error in a cell (and on a cell that hangs past the limit)
    NotebookClient(nb, timeout=QUICK_LIMIT_S, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent.parent)}}).execute()
    assert "quick mode" in "".join(nb.cells[1].outputs[0].get("text", ""))
