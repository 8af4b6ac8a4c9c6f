"""Every notebook runs top to bottom (nbclient, JFTO_NOTEBOOK_FAST=1) with outputs stripped in git.

The runs are split over two files so that ``make test``'s two workers (pytest-xdist, one file per
worker at a time) share them: 01, 02, 05 and 06 here (05 simulates the plan 01 wrote, 02 reuses 01's
cup models), 03 and 04 in ``test_notebooks_more.py`` (their own tasks, their own cache entries)."""
from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((REPO / "notebooks").glob("[0-9][0-9]_*.ipynb"))
HERE = [p for p in NOTEBOOKS if p.stem[:2] in ("01", "02", "05", "06")]


def test_the_notebooks_exist_and_are_stripped():
    import nbformat

    names = [p.stem for p in NOTEBOOKS]
    assert names == ["01_quickstart", "02_solver_comparison", "03_multimodality",
                     "04_your_own_demonstrations", "05_simulate", "06_constraints"], names
    for p in NOTEBOOKS:
        nb = nbformat.read(p, as_version=4)
        for c in nb.cells:
            if c.cell_type == "code":
                assert c.outputs == [] and c.execution_count is None, f"{p.name}: outputs not stripped"


@pytest.mark.slow
@pytest.mark.parametrize("path", HERE, ids=[p.stem for p in HERE])
def test_notebook_runs(path, monkeypatch):
    run_notebook(path, monkeypatch)


def run_notebook(path, monkeypatch):
    import nbformat
    from nbclient import NotebookClient

    monkeypatch.setenv("JFTO_NOTEBOOK_FAST", "1")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(REPO)}})
    t0 = time.perf_counter()
    client.execute()
    elapsed = time.perf_counter() - t0
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "Traceback" not in text
    print(f"{path.stem}: {elapsed:.1f} s (load {os.getloadavg()[0]:.1f})")
