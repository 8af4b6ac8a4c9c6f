"""The planner plans from what a user supplies: the generator's own fields (its reference grasps,
its carrying width) change nothing, the carrying opening follows from the grasp and the object's
points, and contact phases a task does not declare are found in its demonstrations."""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from jfto_drake.collision.windows import task_windows
from jfto_drake.data.demoset import DemoSet, Demonstration
from jfto_drake.data.registry import resolve_task
from jfto_drake.grasp import grasp_width
from jfto_drake.task_models import carry_opening, grasp_candidates_O, grasp_gripper, human_grasps_gripper_O
from jfto_drake.robot import Piper

from test_data_check import _table_and_box

ROOT = Path(__file__).resolve().parents[1]
GENERATOR_ONLY = ("reference_grasps_O", "object_grasp_width_m")


def _without_generator_fields(ds):
    out = copy.deepcopy(ds)
    for k in GENERATOR_ONLY:
        out.metadata.extra.pop(k, None)
    return out


def test_the_generators_fields_change_no_candidate_and_no_opening(tmp_path):
    ds = DemoSet.load(resolve_task("cup"))
    assert all(k in ds.metadata.extra for k in GENERATOR_ONLY)      # the benchmark ships them
    bare = _without_generator_fields(ds)
    piper = Piper()
    g = grasp_gripper(piper)
    X_h = human_grasps_gripper_O(ds)
    X1, s1 = grasp_candidates_O(ds, g, X_h, cache_dir=tmp_path, return_sources=True)
    X2, s2 = grasp_candidates_O(bare, g, X_h, cache_dir=tmp_path, return_sources=True)
    np.testing.assert_array_equal(X1, X2)
    assert list(s1) == list(s2) and not any("reference" in s for s in s1)
    assert carry_opening(ds, piper) == carry_opening(bare, piper)
    assert carry_opening(ds, piper, X1[0]) == carry_opening(bare, piper, X1[0])


def test_no_planning_module_reads_a_generator_field():
    """The planning path (planning, grasp, density, collision, and the CLI's plan) never names the
    generator's fields; the benchmark's own checks (data/tasks, bench/reference_plans) may."""
    hits = []
    for pkg in ("planning", "grasp", "density", "collision", "cli"):
        for f in (ROOT / "jfto_drake" / pkg).rglob("*.py"):
            text = f.read_text()
            hits += [f"{f.relative_to(ROOT)}: {k}" for k in GENERATOR_ONLY if k in text]
    assert hits == []


def test_grasp_width_is_the_objects_span_between_the_pads():
    # a 3 cm (y) x 2 cm (x) x 8 cm (z) box of points, the grasp at its centre closing along y
    u = np.linspace(-1, 1, 11)
    P = np.stack(np.meshgrid(0.01 * u, 0.015 * u, 0.04 * u), -1).reshape(-1, 3)
    X = np.eye(4)
    np.testing.assert_allclose(grasp_width(X, P), 0.03, atol=1e-12)
    # turned a quarter about z_G: the pads close along the box's x, 2 cm
    Rz = np.array([[0.0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    np.testing.assert_allclose(grasp_width(Rz, P), 0.02, atol=1e-12)
    # a grasp 0.5 m away holds nothing
    far = np.eye(4)
    far[0, 3] = 0.5
    assert np.isnan(grasp_width(far, P))
    piper = Piper()
    demos = DemoSet([Demonstration(np.linspace(0, 1, 3), np.tile(np.eye(4), (3, 1, 1)), name="d0")], P,
                    np.zeros((1, 3)))
    np.testing.assert_allclose(carry_opening(demos, piper, X), 0.03 + 0.005, atol=1e-12)
    assert carry_opening(demos, piper, far) == piper.max_opening


def test_undeclared_contacts_are_found_and_reported_declared_ones_are_used():
    n = 60
    s = np.linspace(0, 1, n)
    z = np.where(s < 0.1, 0.0, 0.10)
    z[s >= 0.85] = 0.0                        # put down at the end and rest there
    x = 0.2 + 0.2 * s
    x[s >= 0.85] = x[s >= 0.85][0]
    S, P, X = _table_and_box(z, x)
    ds = DemoSet([Demonstration(s * 5.0, X, name="d0")], P, S)
    w = task_windows(ds)
    assert len(w.contacts) == 1 and w.contacts[0].fixture == "scene"
    assert abs(w.contacts[0].start - 0.85) < 0.03 and w.contacts[0].end == 1.0
    assert "detected" in w.contacts_source and "put-down" in w.contacts_source
    assert w.to_dict()["contacts_source"] == w.contacts_source
    # declared (even as none): the declaration wins and nothing is detected
    meta = {"name": "box", "extra": {"contact_phases": []}}
    w2 = task_windows(DemoSet([Demonstration(s * 5.0, X, name="d0")], P, S, None, meta))
    assert w2.contacts == () and "declared" in w2.contacts_source
