"""The checks the CLI runs before any training: arguments, output locations, the task's files,
and corrupt plan directories; each ends in one line on stderr and exit code 2, nothing written."""
from __future__ import annotations

import numpy as np
import pytest

from jfto_drake.cli.main import main


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err
    return err


@pytest.mark.parametrize("extra, needle", [
    (["--waypoints", "0"], "--waypoints"), (["--waypoints", "1"], "--waypoints"),
    (["--starts", "0"], "--starts"), (["--workers", "0"], "--workers"), (["--seed", "-1"], "--seed"),
    (["--iterations", "0"], "--iterations"),
    (["--parameterization", "bspline", "--control-points", "2"], "--control-points"),
])
def test_plan_argument_errors(tmp_path, capsys, extra, needle):
    out = tmp_path / "out"
    assert main(["plan", "--task", "cup", "--out", str(out), "--cache", str(tmp_path / "c"), *extra]) == 2
    _one_line_error(capsys, needle)
    assert not out.exists() and not (tmp_path / "c").exists()


def test_plan_output_errors(tmp_path, capsys):
    f = tmp_path / "a_file"
    f.write_text("x")
    for out, needle in ((f, "not a directory"), (f / "sub", "is a file"), ("/proc/jfto_out", "cannot write")):
        assert main(["plan", "--task", "cup", "--out", str(out), "--cache", str(tmp_path / "c")]) == 2
        _one_line_error(capsys, "--out", needle)
    assert main(["plan", "--task", "cup", "--out", str(tmp_path / "o"), "--cache", "/proc/jfto_cache"]) == 2
    _one_line_error(capsys, "--cache", "cannot write")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]      # no probe file left behind


def test_data_show_output_errors(tmp_path, capsys):
    assert main(["data", "show", "--task", "cup", "--out", "/proc/x.png"]) == 2
    _one_line_error(capsys, "/proc/x.png", "cannot write")
    assert main(["data", "show", "--task", "cup", "--out", str(tmp_path / "x.jpg")]) == 2
    _one_line_error(capsys, ".png")
    assert main(["data", "show", "--task", "cup", "--out", str(tmp_path)]) == 2
    _one_line_error(capsys, "is a directory")


def _plan_dir(tmp_path):
    from jfto_drake.sim.plan_io import PlanData, save_plan

    d = tmp_path / "run"
    q = np.zeros((5, 6))
    save_plan(d, PlanData(q=q, X_OG=np.eye(4), t=np.linspace(0, 1, 5)))
    (d / "report.json").write_text('{"task": "cup"}')
    return d


@pytest.mark.parametrize("corrupt, needle", [
    ("plan_bytes", "pickle"), ("plan_truncated", "truncated"), ("plan_nan", "'q'"), ("plan_sheared", "'X_OG'"),
    ("report_list", "JSON array"), ("report_deep", "nested"), ("report_type", "'task'"),
    ("simulation_bad", "'recording'"),
])
@pytest.mark.parametrize("command", ["simulate", "view"])
def test_corrupt_plan_directory_is_one_line(tmp_path, capsys, command, corrupt, needle):
    d = _plan_dir(tmp_path)
    if corrupt == "plan_bytes":
        (d / "plan.npz").write_bytes(b"\x80\x04this is a pickle")
    elif corrupt == "plan_truncated":
        b = (d / "plan.npz").read_bytes()
        (d / "plan.npz").write_bytes(b[: len(b) // 2])
    elif corrupt == "plan_nan":
        np.savez(d / "plan.npz", q=np.full((5, 6), np.nan), X_OG=np.eye(4))
    elif corrupt == "plan_sheared":
        np.savez(d / "plan.npz", q=np.zeros((5, 6)), X_OG=np.eye(4) + np.triu(np.full((4, 4), 0.1), 1) * [1, 1, 1, 0])
    elif corrupt == "report_list":
        (d / "report.json").write_text("[1, 2]")
    elif corrupt == "report_deep":
        (d / "report.json").write_text("[" * 100_000 + "]" * 100_000)
    elif corrupt == "report_type":
        (d / "report.json").write_text('{"task": 3}')
    elif corrupt == "simulation_bad":
        if command == "simulate":
            pytest.skip("simulate writes simulation.json; it does not read it")
        (d / "simulation.json").write_text('{"recording": [1, 2]}')
    args = [command, str(d)] + (["--seconds", "0"] if command == "view" else ["--no-html", "--no-figures"])
    assert main(args) == 2
    file = {"plan": "plan.npz", "repo": "report.json", "simu": "simulation.json"}[corrupt[:4]]
    _one_line_error(capsys, needle, str(d / file))


@pytest.mark.parametrize("text, needle", [
    ("{not json", "not valid JSON"), ("[]", "JSON array"),
    ('{"format": "jfto-recording", "format_version": 1, "t": [0.0]}', "'cameras': missing"),
])
def test_extract_from_a_broken_recording_is_one_line(tmp_path, capsys, text, needle):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from _file_fixtures import write_recording

    rec = write_recording(tmp_path / "rec")
    (rec / "recording.json").write_text(text)
    out = tmp_path / "out"
    assert main(["data", "extract", str(rec), "--out", str(out)]) == 2
    _one_line_error(capsys, needle, str(rec / "recording.json"))
    assert not out.exists()
