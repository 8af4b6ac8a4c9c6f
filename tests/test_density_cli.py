"""`jfto train density` end to end on a shipped task with a tiny model."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from jfto_drake.data.registry import shipped_task_dir


def test_train_density_cli_writes_checkpoint_and_figures(tmp_path):
    task = shipped_task_dir("hammer")
    if not (task / "task.json").is_file():
        pytest.skip(f"{task} not generated")
    out = tmp_path / "dens"
    r = subprocess.run([sys.executable, "-m", "jfto_drake.cli.main", "train", "density", "--task", "hammer", "--out", str(out), "--quick"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.loads((out / "train_density.json").read_text())
    for png in ("density_samples.png", "density_slices.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    from jfto_drake.data.demoset import DemoSet
    from jfto_drake.density import FlowDensity

    m = FlowDensity.load(out)
    demos = DemoSet.load(task)
    X = np.asarray(demos.resample(m.config.n_phase)).reshape(-1, 4, 4)
    s = np.tile(demos.phase_grid(m.config.n_phase), len(demos))
    assert m.log_prob(X, s, exact=True).mean() == pytest.approx(summary["mean_log_prob_demos_exact"], abs=1e-9)
    # the smoothing chosen from the demonstrations: in the summary and the checkpoint alike
    assert summary["smoothing"] == m.smoothing and m.smoothing["mode"] == "chosen"
    assert all(v > 0 for v in m.smoothing["std_t_m"] + m.smoothing["std_r_rad"])


def test_train_density_cli_unknown_task_is_a_clear_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "jfto_drake.cli.main", "train", "density", "--task", "nope", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert "nope" in (r.stderr + r.stdout) and "Traceback" not in r.stderr
