"""Initial guesses: IK along a demonstration for several grasps.

For a grasp ``X_OG`` and demonstration ``k`` the gripper should follow
``X_WG_target[t] = X_WO_demo[k, t] X_OG``; we solve IK waypoint by waypoint, each warm
started from the previous solution. Unreached waypoints are kept (the IK's best
effort) and reported, so an unreachable task still yields a guess and a clear report.
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass

import numpy as np

from jfto_drake import geometry as G


@dataclass
class Start:
    """One initial guess: ``q`` (T+1, 6), the grasp it was made for, the demo it follows,
    and which waypoints IK reached (T+1,) bool."""

    q: np.ndarray
    X_OG: np.ndarray
    demo: int
    grasp_index: int
    reached: np.ndarray
    source: str = ""

    @property
    def reach_fraction(self) -> float:
        return float(np.mean(self.reached))


def _check_rank_by(rank_by: str) -> None:
    if rank_by not in ("trajectory", "t0"):
        raise ValueError(f"rank_by must be 'trajectory' or 't0', got {rank_by!r}")


def rank_grasps_near_human(X_OG: np.ndarray, X_OG_human: np.ndarray, gamma: float = 0.5) -> np.ndarray:
    """Order of GPG grasps ``X_OG`` (N,4,4) by D_SE3 to the nearest human grasp (K,4,4)."""
    if len(X_OG) == 0:
        return np.zeros(0, dtype=np.int64)
    if len(X_OG_human) == 0:
        return np.arange(len(X_OG))
    d = G.pose_distance(X_OG[:, None], X_OG_human[None], gamma).min(axis=1)
    return np.argsort(d, kind="stable")


def _ik_kwargs(piper, restarts: int) -> dict:
    """``restarts=`` when the robot's ``ik`` takes it (warm-started waypoints need none)."""
    try:
        params = inspect.signature(piper.ik).parameters
    except (TypeError, ValueError):  # pragma: no cover
        return {}
    return {"restarts": restarts} if "restarts" in params else {}


def ik_along(piper, X_WG_targets: np.ndarray, q_seed: np.ndarray | None = None,
             pos_tol: float = 5e-3, rot_tol: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """IK for each target pose (T+1, 4, 4) warm-started from the previous -> (q (T+1,6), reached (T+1,))."""
    T1 = len(X_WG_targets)
    q = np.zeros((T1, len(piper.q_lower)))
    ok = np.zeros(T1, dtype=bool)
    prev = piper.q_home if q_seed is None else q_seed
    kw = _ik_kwargs(piper, 1)
    for t in range(T1):
        q_t, success = piper.ik(X_WG_targets[t], q_init=prev, pos_tol=pos_tol, rot_tol=rot_tol, **kw)
        q[t] = np.clip(np.asarray(q_t, float), piper.q_lower, piper.q_upper)
        ok[t] = bool(success)
        prev = q[t]
    return q, ok


def make_starts(piper, X_WO_demos: np.ndarray, X_OG_candidates: np.ndarray, n_starts: int,
                demos_to_use: list[int] | None = None, progress=None, rank_by: str = "trajectory") -> list[Start]:
    """Up to ``n_starts`` guesses from grasp candidates (K,4,4) and demos (n, T+1, 4, 4).

    Each candidate is first checked by IK at t = 0 (cheap); reachable ones are followed
    along their demonstration. Candidates cycle over ``demos_to_use`` (all by default)
    so multimodal tasks get guesses along each strategy. Sorted by reach fraction, or with
    ``rank_by="t0"`` by whether the first waypoint is reached, then the candidates' order
    (the sequential baseline; see :func:`make_starts_batched`).
    """
    _check_rank_by(rank_by)
    demos_to_use = list(range(len(X_WO_demos))) if demos_to_use is None else demos_to_use
    starts: list[Start] = []
    tried = 0
    n_try = min(len(X_OG_candidates), max(2 * n_starts, n_starts + 2))
    for i in range(n_try):
        k = demos_to_use[i % len(demos_to_use)]
        X_OG = X_OG_candidates[i]
        targets = X_WO_demos[k] @ X_OG
        q0, ok0 = piper.ik(targets[0], q_init=piper.q_home, pos_tol=5e-3, rot_tol=0.05)
        tried += 1
        if not ok0 and len(starts) + (n_try - i - 1) >= n_starts:
            continue  # unreachable at t = 0 and others remain
        q, ok = ik_along(piper, targets, q_seed=np.asarray(q0, float))
        starts.append(Start(q=q, X_OG=X_OG, demo=k, grasp_index=i, reached=ok))
        if progress is not None:
            progress(len(starts), n_starts, {"stage": "initial guesses"})
        if rank_by == "t0" and sum(bool(s.reached[0]) for s in starts) >= n_starts:
            break
        if len(starts) >= n_starts and sum(s.reach_fraction == 1.0 for s in starts) >= n_starts:
            break
    starts.sort(key=(lambda s: -float(s.reached[0])) if rank_by == "t0" else (lambda s: -s.reach_fraction))
    return starts[:n_starts]


def batched_ik(fk, X_target: np.ndarray, q_init: np.ndarray, q_lower: np.ndarray, q_upper: np.ndarray,
               iters: int = 30, damping: float = 1e-4, rot_weight: float = 0.3,
               step_max: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Damped least-squares IK for N targets at once with the torch FK's spatial Jacobian.

    X_target (N, 4, 4), q_init (N, 6) -> q (N, 6) within limits, position error (N,) m,
    rotation error (N,) rad. ``rot_weight`` (m/rad) scales the rotation residual.
    Needs ``fk.X_WG_and_jacobian`` (contract 1 torch FK).
    """
    import torch

    from jfto_drake.geometry import lie_torch as GT

    Xt = torch.as_tensor(np.asarray(X_target, float))
    q = torch.as_tensor(np.asarray(q_init, float)).clone()
    lo, hi = torch.as_tensor(q_lower, dtype=q.dtype), torch.as_tensor(q_upper, dtype=q.dtype)
    W = torch.tensor([rot_weight] * 3 + [1.0] * 3, dtype=q.dtype)
    eye = torch.eye(6, dtype=q.dtype)
    with torch.no_grad():
        for _ in range(iters):
            X, J = fk.X_WG_and_jacobian(q)
            e_w = GT.so3_log(Xt[:, :3, :3] @ X[:, :3, :3].transpose(1, 2))  # rotation error in W
            e_v = Xt[:, :3, 3] - X[:, :3, 3]
            e = torch.cat([e_w, e_v], dim=1) * W
            Jw = J * W[None, :, None]
            dq = (Jw.transpose(1, 2) @ torch.linalg.solve(Jw @ Jw.transpose(1, 2) + damping * eye, e[:, :, None]))[..., 0]
            dq = dq.clamp(-step_max, step_max)
            q = torch.maximum(torch.minimum(q + dq, hi), lo)
        X = fk.X_WG(q)
        pos = (Xt[:, :3, 3] - X[:, :3, 3]).norm(dim=1)
        rot = GT.rotation_angle(Xt[:, :3, :3], X[:, :3, :3])
    return q.numpy(), pos.numpy(), rot.numpy()


def _follow_pairs(fk, q_lower, q_upper, X_WO_demos, X_OG, g_of, demo_of, seeds, n_seeds: int, pos_tol: float,
                  rot_tol: float, max_follow: int, follow_iters: int):
    """The IK of :func:`make_starts_batched` for pairs (grasp ``g_of[i]``, demonstration ``demo_of[i]``):
    the first waypoint from ``seeds`` (n_seeds P, 6) (the smallest error kept), then the ``max_follow``
    pairs with the smallest error followed along their demonstration. Returns ``keep`` (F,) pair
    indices, ``q`` (F, T1, 6) and ``reached`` (F, T1)."""
    P, T1 = len(g_of), X_WO_demos.shape[1]
    targets0 = X_WO_demos[demo_of, 0] @ X_OG[g_of]                           # (P, 4, 4)
    q0, p0, r0 = batched_ik(fk, np.tile(targets0, (n_seeds, 1, 1)), seeds, q_lower, q_upper, iters=40)
    err0 = (p0 / pos_tol + r0 / rot_tol).reshape(n_seeds, P)
    best_seed = np.argmin(err0, axis=0)
    e0 = err0[best_seed, np.arange(P)]
    keep = np.argsort(e0, kind="stable")[:max_follow]                        # the pairs worth following
    F = len(keep)
    targets = X_WO_demos[demo_of[keep]] @ X_OG[g_of[keep]][:, None]          # (F, T1, 4, 4)
    q = np.zeros((F, T1, 6))
    reached = np.zeros((F, T1), bool)
    q[:, 0] = q0.reshape(n_seeds, P, 6)[best_seed, np.arange(P)][keep]
    reached[:, 0] = (p0.reshape(n_seeds, P)[best_seed, np.arange(P)][keep] <= pos_tol) & \
                    (r0.reshape(n_seeds, P)[best_seed, np.arange(P)][keep] <= rot_tol)
    for t in range(1, T1):
        qt, pt, rt = batched_ik(fk, targets[:, t], q[:, t - 1], q_lower, q_upper, iters=follow_iters)
        q[:, t] = qt
        reached[:, t] = (pt <= pos_tol) & (rt <= rot_tol)
    return keep, q, reached


def follow_grasps(fk, q_lower: np.ndarray, q_upper: np.ndarray, q_home: np.ndarray, X_WO_demos: np.ndarray,
                  X_OG: np.ndarray, demos, n_seeds: int = 4, seed: int = 0, pos_tol: float = 5e-3,
                  rot_tol: float = 0.05, follow_iters: int = 8) -> list[Start]:
    """One guess per (grasp ``X_OG[i]``, demonstration ``demos[i]``), batched: what
    ``make_starts_batched(..., X_OG[i][None], 1, demos_to_use=[demos[i]])`` gives for each pair alone
    (the same IK seeds per pair), in one IK pass over all pairs instead of one per pair."""
    X_OG = np.asarray(X_OG, float).reshape(-1, 4, 4)
    demos = np.asarray(demos, dtype=np.int64).reshape(-1)
    P = len(X_OG)
    if P == 0:
        return []
    if len(demos) != P:
        raise ValueError(f"follow_grasps: {P} grasps but {len(demos)} demonstrations")
    rng = np.random.default_rng(seed)
    draws = [rng.uniform(q_lower, q_upper, size=(1, 6)) for _ in range(n_seeds - 1)]   # one pair's seeds
    seeds = np.concatenate([np.tile(q_home, (P, 1))] + [np.tile(d, (P, 1)) for d in draws])
    keep, q, reached = _follow_pairs(fk, q_lower, q_upper, X_WO_demos, X_OG, np.arange(P), demos, seeds, n_seeds,
                                     pos_tol, rot_tol, P, follow_iters)
    at = np.empty(P, np.int64)
    at[keep] = np.arange(P)
    return [Start(q=q[at[i]], X_OG=X_OG[i], demo=int(demos[i]), grasp_index=0, reached=reached[at[i]],
                  source="batched_ik") for i in range(P)]


def make_starts_batched(fk, q_lower: np.ndarray, q_upper: np.ndarray, q_home: np.ndarray, X_WO_demos: np.ndarray,
                        X_OG_candidates: np.ndarray, n_starts: int, human_distance: np.ndarray | None = None,
                        n_seeds: int = 4, seed: int = 0, pos_tol: float = 5e-3, rot_tol: float = 0.05,
                        demos_to_use: list[int] | None = None, max_pairs: int = 1024, max_follow: int = 128,
                        valid: np.ndarray | None = None, sources: np.ndarray | None = None,
                        v_max: np.ndarray | None = None, dt: float | None = None,
                        follow_iters: int = 8, clearance_q0=None, rank_by: str = "trajectory",
                        cache: dict | None = None) -> list[Start]:
    """Initial guesses for (grasp, demonstration) pairs at once (batched torch IK), best ``n_starts`` kept.

    Every grasp candidate (K, 4, 4) is paired with up to ``max_pairs // K`` (at least one)
    demonstrations of ``demos_to_use`` (all by default; candidate i starts at demo
    ``i mod n`` so the demonstrations are spread). Stage 1 solves the first waypoint of every
    pair from ``n_seeds`` seeds (q_home and random in-limit ones, the smallest error kept);
    stage 2 follows the demonstration for the ``max_follow`` pairs with the smallest t = 0
    error, each waypoint warm-started from the previous solution (``follow_iters`` damped
    least-squares steps), so the guess moves continuously along the path instead of
    restarting from q_home. Ranked by: the share of reached waypoints, the grasp's
    geometric validity (``valid`` (K,) bool, or a (K,) float rank, lower first, when given), staying within the velocity
    limits (``v_max`` (6,) rad/s with ``dt`` s, when given), the robot clearing the scene at
    the grasp (``clearance_q0(q0 (F, 6) tensor) -> (F,)`` m >= 0, when given), then
    ``human_distance`` (K,) (closer first). The best pair of each distinct grasp comes first; other pairs fill up.

    ``rank_by="t0"`` ranks by what is known at t = 0 alone (the sequential baseline, whose grasp
    is chosen before its motion): the first waypoint reached, grasp validity, clearance at the
    grasp, then ``human_distance`` (there: minus the grasp score); the reach along the
    demonstration and the velocity limits do not enter. The guesses are followed all the same
    (they are the second stage's initial trajectory).

    ``cache`` (a dict the caller keeps, e.g. the planner's context): the IK of the pairs depends only on
    the FK, limits, demonstrations, candidates, seed and IK settings, not on the ranking, so a second
    call with the same inputs (the planner's second pass, which ranks by the smooth grasp tests too)
    reuses the first call's solutions.
    """
    _check_rank_by(rank_by)
    K, T1 = len(X_OG_candidates), X_WO_demos.shape[1]
    if K == 0 or n_starts < 1:
        return []
    demos_to_use = list(range(len(X_WO_demos))) if demos_to_use is None else list(demos_to_use)
    nd = len(demos_to_use)
    per = max(1, min(nd, max_pairs // K))
    g_of = np.repeat(np.arange(K), per)                                     # (P,) grasp of each pair
    demo_of = np.array([demos_to_use[(i + j) % nd] for i in range(K) for j in range(per)])
    P = len(g_of)
    X_OG = np.asarray(X_OG_candidates, float)
    key = None
    if cache is not None:
        import hashlib

        h = hashlib.blake2b(digest_size=16)
        for a in (q_lower, q_upper, q_home, X_WO_demos, X_OG, g_of, demo_of):
            h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
        key = ("make_starts_batched", id(fk), h.hexdigest(), n_seeds, seed, pos_tol, rot_tol, max_follow, follow_iters)
    if key is not None and key in cache:
        keep, q, reached = (a.copy() for a in cache[key])
    else:
        rng = np.random.default_rng(seed)
        seeds = np.concatenate([np.tile(q_home, (P, 1))] + [rng.uniform(q_lower, q_upper, size=(P, 6))
                                                             for _ in range(n_seeds - 1)])
        keep, q, reached = _follow_pairs(fk, q_lower, q_upper, X_WO_demos, X_OG, g_of, demo_of, seeds, n_seeds,
                                         pos_tol, rot_tol, max_follow, follow_iters)
        if key is not None:
            cache[key] = (keep.copy(), q.copy(), reached.copy())
    F = len(keep)
    frac = reached.mean(1)
    g = g_of[keep]
    hd = np.zeros(K) if human_distance is None else np.asarray(human_distance, float)
    if valid is None:
        bad_grasp = np.zeros(F)
    elif np.asarray(valid).dtype == bool:
        bad_grasp = (~np.asarray(valid, bool)[g]).astype(float)
    else:
        bad_grasp = np.asarray(valid, float)[g]
    if v_max is not None and dt is not None and T1 > 1:
        vr = np.max(np.abs(np.diff(q, axis=1)) / (np.asarray(v_max, float) * dt), axis=(1, 2))
        too_fast = (vr > 1.0).astype(float)
    else:
        too_fast = np.zeros(F)
    hits = np.zeros(F)
    if clearance_q0 is not None:
        import torch

        with torch.no_grad():
            hits = (np.asarray(clearance_q0(torch.as_tensor(q[:, 0]))) < 0).astype(float)
    if rank_by == "t0":
        order = np.lexsort((hd[g], hits, bad_grasp, -reached[:, 0].astype(float)))
    else:
        order = np.lexsort((hd[g], hits, too_fast, bad_grasp, -frac))
    first, rest, seen = [], [], set()
    for i in order:
        (rest if int(g[i]) in seen else first).append(i)
        seen.add(int(g[i]))
    chosen = (first + rest)[:n_starts]
    src = (lambda i: "batched_ik" if sources is None else f"batched_ik:{sources[int(g[i])]}")
    return [Start(q=q[i], X_OG=X_OG[g[i]], demo=int(demo_of[keep][i]), grasp_index=int(g[i]), reached=reached[i],
                  source=src(i)) for i in chosen]


def reseat_starts(starts: list[Start], grasp_geometry, grasp_valid, follow, min_reach_ratio: float = 0.85,
                  reach=None, follow_many=None) -> list[Start]:
    """Starts whose grasp is outside the smooth grasp bounds get the nearest grasp within them.

    For each start with ``grasp_geometry.satisfied(X_OG)`` False, the grasp is turned and
    re-centred by :meth:`~jfto_drake.grasp.grasp_geometry.GraspGeometry.seat_search`; when that
    finds one that ``grasp_valid(X_OG) -> bool`` (the verification's check) accepts,
    ``follow(X_OG, demo) -> Start`` makes the guess again along the same demonstration, and it
    replaces the old start unless its reach fraction falls below ``min_reach_ratio`` times the old
    one. Solder's only reachable starts had grasps 16-29 deg off flush and below the antipodal
    bound, and SNOPT stopped after 11 evaluations (info 43) from them. The source gets ``+seated``.
    Then (stable) the starts within the bounds that reach at least ``min_reach_ratio`` times the
    best reach come first: figure8's seated human grasp reaches 29 of 33 waypoints, and from the
    unseated one (all 33) SNOPT dragged the grasp flush and left a jerky path (accelerations
    ~20 rad/s^2, a wrist joint saturated in simulation). ``reach(start) -> float`` replaces the
    reach fraction in both comparisons (the sequential baseline: whether the first waypoint is reached).
    ``follow_many(grasps, demos) -> [Start or None]``, when given, makes all the new guesses in one call
    (:func:`follow_grasps`) instead of ``follow`` once per start.
    """
    reach = reach or (lambda s: s.reach_fraction)
    out = []
    bad = [i for i, s in enumerate(starts) if not bool(grasp_geometry.satisfied(s.X_OG[None])[0])]
    seated = dict(zip(bad, zip(*grasp_geometry.seat_search(np.stack([starts[i].X_OG for i in bad]))))) if bad else {}
    todo = [i for i in bad if seated[i][1] and grasp_valid(seated[i][0])]
    if follow_many is not None and todo:
        new_of = dict(zip(todo, follow_many([seated[i][0] for i in todo], [starts[i].demo for i in todo])))
    else:
        new_of = {i: follow(seated[i][0], starts[i].demo) for i in todo}
    for i, s in enumerate(starts):
        new = new_of.get(i)
        if new is not None and reach(new) >= min_reach_ratio * reach(s):
            new.grasp_index, new.source = s.grasp_index, f"{s.source}+seated"
            out.append(new)
            continue
        out.append(s)
    if not out:
        return out
    best = max(reach(s) for s in out)
    first = [bool(grasp_geometry.satisfied(s.X_OG[None])[0]) and reach(s) >= min_reach_ratio * best
             for s in out]
    return [s for s, f in zip(out, first) if f] + [s for s, f in zip(out, first) if not f]


def blend_starts(fk, q_lower: np.ndarray, q_upper: np.ndarray, q_home: np.ndarray, X_WO_demos: np.ndarray,
                 X_OG: np.ndarray, demo_a: int, demo_b: int, weights: np.ndarray, noise_rad: float = 0.0,
                 seed: int = 0, n_seeds: int = 8, follow_iters: int = 10, pos_tol: float = 5e-3,
                 rot_tol: float = 0.05) -> list[Start]:
    """Initial guesses along blends of two demonstrations (the multimodality study), one per weight.

    For weight w in [0, 1] the object path is ``p = (1 - w) p_a + w p_b`` (positions of
    demonstrations ``demo_a``, ``demo_b`` on the phase grid) with the rotations of the nearer
    demonstration; the gripper follows it with the grasp ``X_OG`` (4, 4). The first waypoint
    is solved from ``n_seeds`` seeds (q_home, random), every later one warm-started from the
    previous solution (batched damped least squares), so a guess follows its blend
    continuously (IK from q_home at every waypoint jumped between branches by tens of cm).
    ``noise_rad`` adds seeded N(0, noise) joint noise *after* the path is solved, clipped to
    the limits. ``Start.demo`` is the nearer demonstration, ``reached`` per waypoint.
    """
    w = np.asarray(weights, float).reshape(-1)
    D = np.asarray(X_WO_demos, float)
    X = np.where((w < 0.5)[:, None, None, None], D[demo_a][None], D[demo_b][None]).copy()   # (W, T1, 4, 4)
    X[..., :3, 3] = (1 - w)[:, None, None] * D[demo_a, :, :3, 3] + w[:, None, None] * D[demo_b, :, :3, 3]
    targets = X @ np.asarray(X_OG, float)
    Wn, T1 = targets.shape[:2]
    rng = np.random.default_rng(seed)
    seeds = np.concatenate([np.tile(q_home, (Wn, 1))] + [rng.uniform(q_lower, q_upper, size=(Wn, 6))
                                                          for _ in range(n_seeds - 1)])
    q0, p0, r0 = batched_ik(fk, np.tile(targets[:, 0], (n_seeds, 1, 1)), seeds, q_lower, q_upper, iters=40)
    err = (p0 / pos_tol + r0 / rot_tol).reshape(n_seeds, Wn)
    b = np.argmin(err, axis=0)
    q = np.zeros((Wn, T1, 6))
    ok = np.zeros((Wn, T1), bool)
    q[:, 0] = q0.reshape(n_seeds, Wn, 6)[b, np.arange(Wn)]
    ok[:, 0] = (p0.reshape(n_seeds, Wn)[b, np.arange(Wn)] <= pos_tol) & (r0.reshape(n_seeds, Wn)[b, np.arange(Wn)] <= rot_tol)
    for t in range(1, T1):
        qt, pt, rt = batched_ik(fk, targets[:, t], q[:, t - 1], q_lower, q_upper, iters=follow_iters)
        q[:, t], ok[:, t] = qt, (pt <= pos_tol) & (rt <= rot_tol)
    if noise_rad > 0:
        q = np.clip(q + rng.normal(scale=noise_rad, size=q.shape), q_lower, q_upper)
    return [Start(q=q[i], X_OG=np.asarray(X_OG, float), demo=int(demo_a if w[i] < 0.5 else demo_b), grasp_index=0,
                  reached=ok[i], source=f"blend w={w[i]:.3f}") for i in range(Wn)]
