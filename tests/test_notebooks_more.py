"""Notebooks 03 and 04 top to bottom (see ``test_notebooks.py``: split for the two test workers)."""
from __future__ import annotations

import pytest

from test_notebooks import NOTEBOOKS, run_notebook

MORE = [p for p in NOTEBOOKS if p.stem[:2] in ("03", "04")]


def test_every_notebook_is_run_by_one_of_the_two_files():
    from test_notebooks import HERE

    assert sorted(p.stem for p in HERE + MORE) == sorted(p.stem for p in NOTEBOOKS)


@pytest.mark.slow
@pytest.mark.parametrize("path", MORE, ids=[p.stem for p in MORE])
def test_notebook_runs(path, monkeypatch):
    run_notebook(path, monkeypatch)
