"""The first-plan benchmark's runner and summary, on a stand-in ``jfto`` (no training)."""
from __future__ import annotations

import json
import textwrap

import pytest

from jfto_drake.bench import first_plan as FP

_STUB_MAIN = textwrap.dedent('''
    import json, sys, time
    from pathlib import Path

    def main():
        a = sys.argv[1:]
        out = Path(a[a.index("--out") + 1])
        block = bytearray(200 * 2**20)          # 200 MiB resident for a while: the peak the runner sees
        for i in range(0, len(block), 4096):
            block[i] = 1
        time.sleep(1.0)
        out.mkdir(parents=True, exist_ok=True)
        task = a[a.index("--task") + 1]
        rep = {"success": task != "bad", "metrics": {"avg_dist_diff_m": 0.01, "avg_log_density": 1.5},
               "timing": {"total_s": 1.2, "load_models_s": 1.0, "models_trained": True,
                          "load_stages_s": {"density": 0.4, "grasp_fit_stages": {"gpg": 0.1, "labels": 0.2}}}}
        (out / "report.json").write_text(json.dumps(rep))
        return 0
''')


@pytest.fixture
def stub_src(tmp_path):
    src = tmp_path / "stub"
    (src / "jfto_drake" / "cli").mkdir(parents=True)
    (src / "jfto_drake" / "__init__.py").write_text("")
    (src / "jfto_drake" / "cli" / "__init__.py").write_text("")
    (src / "jfto_drake" / "cli" / "main.py").write_text(_STUB_MAIN)
    return src


def test_run_one_times_the_plan_and_reads_its_report(stub_src, tmp_path):
    """A run counts the process's wall time, its peak resident memory (the 200 MiB it holds),
    and reads verified, the stages (plan = total - load) and the metrics from report.json;
    the cache folder it gets is empty."""
    cache = tmp_path / "cache" / "cup"
    cache.mkdir(parents=True)
    (cache / "old").write_text("stale")
    row = FP.run_one(stub_src, "cup", tmp_path / "plans" / "cup", cache)
    assert row["returncode"] == 0 and row["verified"] is True and not (cache / "old").exists()
    assert row["wall_s"] >= 1.0
    assert 200 <= row["peak_rss_mb"] < 1000
    assert row["stages_s"]["plan_s"] == pytest.approx(0.2)
    assert row["stages_s"]["density"] == 0.4 and row["avg_log_density"] == 1.5
    assert row["stages_s"]["before_job_s"] == pytest.approx(row["wall_s"] - 1.2)


def test_summary_against_the_targets():
    rows = [{"code": "new", "task": t, "wall_s": w, "peak_rss_mb": 900.0, "verified": v, "avg_dist_diff_m": d}
            for t, w, v, d in (("cup", 80.0, True, 0.01), ("hammer", 100.0, True, 0.03), ("drill", 140.0, False, 9.0))]
    rows += [{"code": "old", "task": "cup", "wall_s": 400.0, "peak_rss_mb": 1500.0, "verified": True,
              "avg_dist_diff_m": 0.01}]
    s = FP.summarise(rows)
    assert s["new"]["median_wall_s"] == 100.0 and s["new"]["worst_wall_s"] == 140.0
    assert s["new"]["verified"] == 2 and s["new"]["median_avg_dist_diff_m"] == pytest.approx(0.02)  # verified only
    assert s["new"]["meets_target"] is False                      # median 100 s > 90 s
    assert s["old"]["meets_target"] is False and s["old"]["runs"] == 1
    s2 = FP.summarise([dict(r, wall_s=60.0) for r in rows[:3]])
    assert s2["new"]["meets_target"] is True


def test_a_missing_baseline_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(FP, "ROOT", tmp_path)
    with pytest.raises(FileNotFoundError, match="source folder"):
        FP.code_source(str(tmp_path / "no_such_commit"))


def test_a_plan_without_report_says_where_its_log_is(tmp_path):
    src = tmp_path / "broken"
    (src / "jfto_drake" / "cli").mkdir(parents=True)
    (src / "jfto_drake" / "__init__.py").write_text("")
    (src / "jfto_drake" / "cli" / "__init__.py").write_text("")
    (src / "jfto_drake" / "cli" / "main.py").write_text("def main():\n    raise SystemExit(3)\n")
    row = FP.run_one(src, "cup", tmp_path / "plans" / "cup", tmp_path / "cache" / "cup")
    assert row["returncode"] == 3 and "no report.json" in row["error"] and row["log"] in row["error"]
    json.dumps(row)


def test_jfto_bench_takes_the_first_plan_part(tmp_path, monkeypatch):
    """``jfto bench --parts first_plan`` runs only the first-plan benchmark, on --tasks, with the
    baselines given, and writes its summary into bench.json."""
    from jfto_drake.bench import harness as B
    from jfto_drake.cli.main import main

    seen = {}

    def fake(tasks, out_dir, baselines=(), simulate=False, quick=False):
        seen.update(tasks=tasks, out_dir=out_dir, baselines=baselines, quick=quick)
        return {"summary": {"this": {"median_wall_s": 80.0}}}

    monkeypatch.setattr(B, "run_first_plan_part", fake)
    for name in ("run_table1", "run_solver_comparison", "run_multimodality"):
        monkeypatch.setattr(B, name, lambda *a, **k: pytest.fail("only first_plan should run"))
    assert main(["bench", "--parts", "first_plan", "--tasks", "cup", "drill", "--first-plan-baseline", "main",
                 "--out", str(tmp_path)]) == 0
    assert seen == {"tasks": ["cup", "drill"], "out_dir": tmp_path / "first_plan", "baselines": ["main"], "quick": False}
    assert json.loads((tmp_path / "bench.json").read_text())["first_plan"] == {"this": {"median_wall_s": 80.0}}
