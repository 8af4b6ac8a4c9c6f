"""The static scene in simulation: the task's fixture meshes where they are known.

A benchmark task (``task.json`` ``extra.generator == "jfto_drake.data.tasks"``) was made
from known fixtures (``jfto_drake.data.scenes.make_scene`` with the stored
``scene_anchors``): the table, the rest block the object lies on, the nail block, the
holder. The simulation uses those meshes (as convex pieces, ``object_shape``) instead of
boxes around the scene cloud's voxels, so the object rests on its real support at its
demonstrated start pose and a finger that grazes a fixture is not a voxel artefact.
For any other demonstration set the caller falls back to the cloud
(``world.scene_boxes``). The generator's inference-only obstacles
(``extra.inference_obstacles``) are not added: the planner does not see them either.
"""
from __future__ import annotations

import numpy as np

BENCHMARK_GENERATOR = "jfto_drake.data.tasks"


def task_fixtures(demos) -> list[tuple[str, np.ndarray, np.ndarray]] | None:
    """[(name, V (n, 3) in W, F (m, 3))] of the fixtures of a generated benchmark task, else None.

    Returns None too when the stored scene cloud does not lie on the rebuilt fixtures
    (median distance of the cloud to the fixtures' surfaces, sampled every ~3 mm, over 5 mm), i.e. the set was edited.
    """
    md = getattr(demos, "metadata", None)
    extra = (getattr(md, "extra", None) or {}) if md is not None else {}
    if extra.get("generator") != BENCHMARK_GENERATOR:
        return None
    from jfto_drake.data.scenes import make_scene

    try:
        scene = make_scene(str(md.name), extra.get("scene_anchors") or {})
    except KeyError:
        return None
    out = [(f.name, np.asarray(f.mesh[0], float), np.asarray(f.mesh[1], np.int64)) for f in scene.fixtures]
    cloud = np.asarray(getattr(demos, "scene_points_W", None) if demos.scene_points_W is not None else [])
    if len(cloud):
        from scipy.spatial import cKDTree

        from jfto_drake.data.mesh import sample_surface, triangle_areas

        rng = np.random.default_rng(0)
        surf = np.vstack([sample_surface(V, F, int(np.clip(triangle_areas(V, F).sum() / 0.003**2, 500, 2e5)), rng)
                          for _, V, F in out])
        d, _ = cKDTree(surf).query(cloud[:: max(1, len(cloud) // 3000)])
        if float(np.median(d)) > 0.005:
            return None
    return out
