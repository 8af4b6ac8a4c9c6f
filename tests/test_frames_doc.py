"""data/README.md's frames (W, O, H, G) against the code that defines them: each frame is
documented with its axes, in agreement with docs/architecture.md, and the stated axes are
the ones the code computes (the human pinch frame from keypoints, the gripper frame)."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _frames_table(text: str) -> dict[str, str]:
    rows = re.findall(r"^\| \*\*([WOHG])\*\* (.+)$", text, flags=re.M)
    return {k: v for k, v in rows}


def test_every_frame_is_documented_with_its_axes_as_in_the_architecture():
    readme = (REPO / "data" / "README.md").read_text()
    arch = (REPO / "docs" / "architecture.md").read_text()
    rows = _frames_table(readme)
    assert sorted(rows) == ["G", "H", "O", "W"]
    assert "x_W forward" in rows["W"] and "y_W left" in rows["W"] and "z_W up" in rows["W"]
    assert "x forward" in arch and "y left, z up" in arch
    for axis in ("y_H from the thumb tip to the index tip", "z_H from the wrist toward the pinch point",
                 "x_H = y_H x z_H"):
        assert axis in rows["H"]
    for axis in ("y_G along the closing direction", "z_G out of the palm", "x_G = y_G x z_G",
                 "finger `link8` on +y_G"):
        assert axis in rows["G"]
    assert "finger `link8` on +y_G" in arch and "z_G out of the palm" in arch
    # the object frame's origin conventions, and no stale claim left in the architecture
    flat = " ".join(readme.split())
    assert "the cup and the bowl at the bottom centre with z_O up their axis" in flat
    assert "O is not the centre of mass" in flat and "bounding box" not in arch


def test_the_documented_human_axes_are_the_ones_computed_from_keypoints():
    from jfto_drake.grasp.human import pinch_from_keypoints

    rng = np.random.default_rng(3)
    K = rng.normal(0.0, 0.02, (21, 3)) + [0.3, 0.0, 0.1]
    K[0] = [0.20, 0.00, 0.10]                    # wrist
    K[4] = [0.30, -0.02, 0.12]                   # thumb tip
    K[8] = [0.30, 0.03, 0.12]                    # index tip
    X, opening = pinch_from_keypoints(K)
    pinch = 0.5 * (K[4] + K[8])
    y = (K[8] - K[4]) / np.linalg.norm(K[8] - K[4])
    d = pinch - K[0]
    z = d - (d @ y) * y
    z /= np.linalg.norm(z)
    np.testing.assert_allclose(X[:3, 3], pinch, atol=1e-12)                   # origin: the pinch point
    np.testing.assert_allclose(X[:3, 1], y, atol=1e-12)                       # y_H: thumb tip -> index tip
    np.testing.assert_allclose(X[:3, 2], z, atol=1e-12)                       # z_H: wrist -> pinch point
    np.testing.assert_allclose(X[:3, 0], np.cross(y, z), atol=1e-12)          # x_H = y_H x z_H
    assert opening == np.linalg.norm(K[8] - K[4])


def test_the_documented_gripper_axes_are_the_robots():
    from jfto_drake.robot import Piper

    piper = Piper()
    q = piper.q_home
    X_WG = piper.X_WG(q)
    X_GW = np.linalg.inv(X_WG)
    poses = piper.link_poses(q, 0.06)
    y7, y8 = ((X_GW @ poses[k])[1, 3] for k in ("link7", "link8"))
    assert y8 > 0.02 and y7 < -0.02 and abs(y7 + y8) < 1e-6   # link8 on +y_G, symmetric about G
    assert (X_GW @ poses["link6"])[2, 3] < -0.05            # the palm behind G: z_G points out of it
    R = X_WG[:3, :3]
    np.testing.assert_allclose(R[:, 0], np.cross(R[:, 1], R[:, 2]), atol=1e-9)
    assert X_WG[0, 3] > 0.1                                 # the home grasp lies forward of the base: +x_W
