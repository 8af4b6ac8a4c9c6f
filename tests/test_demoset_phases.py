"""Phase metadata: the lift-off phase from the demonstrations alone, the contact phases from metadata."""
from __future__ import annotations

import numpy as np
import pytest

from jfto_drake.data.demoset import DemoSet, Demonstration, TaskMetadata
from jfto_drake.data.mesh import box, sample_surface
from jfto_drake.data.phases import contact_phases, first_rise_phase, liftoff_phase


def _cube_points(seed=0):
    V, F = box((0.04, 0.04, 0.04), (0.0, 0.0, 0.02))  # O at the bottom centre
    return sample_surface(V, F, 600, np.random.default_rng(seed))


def _lift(t_lift: float, n: int = 101, rate: float = 0.1, extra_yaw: bool = False) -> Demonstration:
    """Object at (0.3, 0, 0) resting until phase ``t_lift``, then rising ``rate`` m per unit phase."""
    s = np.linspace(0.0, 1.0, n)
    X = np.tile(np.eye(4), (n, 1, 1))
    X[:, 0, 3] = 0.3 + 0.2 * s  # it also slides: sliding is not lifting
    X[:, 2, 3] = rate * np.maximum(0.0, s - t_lift)
    if extra_yaw:
        a = 2.0 * s
        X[:, 0, 0], X[:, 0, 1], X[:, 1, 0], X[:, 1, 1] = np.cos(a), -np.sin(a), np.sin(a), np.cos(a)
    global _N
    _N += 1
    return Demonstration(3.0 * s, X, name=f"d{_N}")


_N = 0


def test_liftoff_phase_planted():
    P = _cube_points()
    # rises 5 mm at phase t_lift + 0.05: the first frame above it on the 0.01 grid (lift-offs off the grid)
    ds = DemoSet([_lift(0.305), _lift(0.425, extra_yaw=True), _lift(0.105)], P, np.zeros((10, 3)))
    assert liftoff_phase(ds) == pytest.approx(0.48, abs=1e-9)          # the max over demonstrations
    assert first_rise_phase(P, ds[2].X_WO, ds[2].phase) == pytest.approx(0.16, abs=1e-9)
    assert liftoff_phase(ds, rise_m=0.02) == pytest.approx(0.63, abs=1e-9)
    # never lifted (slides and yaws on the table) -> 1.0
    assert liftoff_phase(DemoSet([_lift(2.0, extra_yaw=True), _lift(0.5)], P, np.zeros((10, 3)))) == 1.0


def test_liftoff_phase_uses_object_points_not_the_origin():
    """A tilt about an edge lifts the far side but not the lowest point: no lift-off; a pure
    rotation that raises every point (lifted by a rotation about a point below) does lift."""
    P = _cube_points()
    n = 51
    s = np.linspace(0, 1, n)
    X = np.tile(np.eye(4), (n, 1, 1))
    a = 0.4 * s  # tilt about the edge at x = +0.02, z = 0: that edge stays on the table
    for k in range(n):
        c, si = np.cos(a[k]), np.sin(a[k])
        R = np.array([[c, 0, -si], [0, 1, 0], [si, 0, c]])
        X[k, :3, :3] = R
        X[k, :3, 3] = np.array([0.02, 0, 0]) - R @ [0.02, 0, 0]
    d, e = Demonstration(s, X, name="a"), Demonstration(s, X, name="b")
    assert np.abs(d.X_WO[:, :3, 3]).max() > 0.005  # the origin moves...
    assert liftoff_phase(DemoSet([d, e], P, np.zeros((10, 3)))) == 1.0  # ...the lowest point does not rise


def test_liftoff_phase_rejects_bad_input():
    ds = DemoSet([_lift(0.3), _lift(0.3)], _cube_points(), np.zeros((10, 3)))
    with pytest.raises(ValueError, match="rise_m"):
        liftoff_phase(ds, rise_m=0.0)


def test_contact_phases_reads_metadata():
    P = _cube_points()
    ds = DemoSet([_lift(0.3), _lift(0.3)], P, np.zeros((10, 3)))
    assert contact_phases(ds) == []
    meta = TaskMetadata(name="t", extra={"contact_phases": [{"fixture": "nail", "start": 0.6, "end": 0.7}]})
    ds = DemoSet([_lift(0.3), _lift(0.3)], P, np.zeros((10, 3)), metadata=meta)
    assert contact_phases(ds) == [{"fixture": "nail", "start": 0.6, "end": 0.7}]
    for bad, msg in (([{"fixture": "nail", "start": 0.8, "end": 0.7}], "start <= end"),
                     ([{"fixture": "nail", "start": 0.1}], "must be")):
        ds.metadata.extra["contact_phases"] = bad
        with pytest.raises(ValueError, match=msg):
            contact_phases(ds)


def test_contact_phases_survive_a_save_load_round_trip(tmp_path):
    meta = TaskMetadata(name="t", extra={"liftoff_phase": 0.25,
                                         "contact_phases": [{"fixture": "foam_block", "start": 0.4, "end": 1.0}]})
    ds = DemoSet([_lift(0.3), _lift(0.3)], _cube_points(), np.random.default_rng(0).normal(size=(50, 3)), metadata=meta)
    ds.save(tmp_path / "t")
    back = DemoSet.load(tmp_path / "t")
    assert contact_phases(back) == [{"fixture": "foam_block", "start": 0.4, "end": 1.0}]
    assert back.metadata.extra["liftoff_phase"] == 0.25
