"""A stand-in for ``jfto_drake.api.Planner`` in the CLI's tests: ``jfto plan`` runs without models.

``fake_planner(monkeypatch, on_init=None, report=None)`` replaces ``api.Planner``: each
construction calls ``on_init(task, kwargs)`` (which may record the settings or raise), and
``plan()`` returns a plan whose ``report`` is a copy of ``report`` and whose ``save`` writes it
as report.json."""
from __future__ import annotations

import copy
import json
from pathlib import Path


class _FakePlan:
    def __init__(self, report: dict):
        self.report = report

    def save(self, out_dir, html: bool = False) -> Path:
        d = Path(out_dir)
        d.mkdir(parents=True, exist_ok=True)
        (d / "report.json").write_text(json.dumps(self.report))
        return d


def fake_planner(monkeypatch, on_init=None, report: dict | None = None) -> None:
    from jfto_drake import api

    class FakePlanner:
        def __init__(self, task, **kwargs):
            if on_init is not None:
                on_init(task, kwargs)

        def plan(self):
            return _FakePlan(copy.deepcopy(report))

    monkeypatch.setattr(api, "Planner", FakePlanner)
