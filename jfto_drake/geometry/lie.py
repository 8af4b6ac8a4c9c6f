"""SO(3) and SE(3) in numpy, batched over leading dimensions.

Conventions (used by the whole project, and mirrored exactly in :mod:`.lie_torch`):

* A rotation vector ``phi`` (..., 3) is axis * angle with angle in [0, pi].
  ``so3_exp(phi) = R`` is Rodrigues' formula; ``so3_log(R)`` returns the rotation
  vector with angle in [0, pi] (at exactly pi the two antipodal vectors describe the
  same rotation; either may be returned).
* A pose ``X`` is a (..., 4, 4) homogeneous matrix ``[[R, p], [0, 1]]``.
* A twist ``xi`` (..., 6) is ordered ``(rho, phi)``: translation part first, rotation
  second. ``se3_exp(xi)`` is the group exponential ``[[exp(phi), V(phi) rho], [0, 1]]``
  with ``V = I + B [phi]x + C [phi]x^2``, ``B = (1 - cos t)/t^2``, ``C = (t - sin t)/t^3``.
  Perturbations are right-multiplied: ``X exp(eps)`` (eps in the body frame).

Small angles use Taylor series so values and derivatives stay finite at the identity;
angles near pi take the logarithm through a unit quaternion (Shepperd's method), which
is well conditioned everywhere.
"""
from __future__ import annotations

import numpy as np

_SMALL = 1e-6


def hat(phi: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) skew-symmetric matrix with hat(a) @ b = a x b."""
    phi = np.asarray(phi, dtype=float)
    x, y, w = phi[..., 0], phi[..., 1], phi[..., 2]
    out = np.zeros(phi.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w, y
    out[..., 1, 0], out[..., 1, 2] = w, -x
    out[..., 2, 0], out[..., 2, 1] = -y, x
    return out


def vee(Omega: np.ndarray) -> np.ndarray:
    """(..., 3, 3) skew-symmetric -> (..., 3)."""
    Omega = np.asarray(Omega, dtype=float)
    return np.stack([Omega[..., 2, 1], Omega[..., 0, 2], Omega[..., 1, 0]], -1)


def _coeffs(theta: np.ndarray):
    """A = sin t / t, B = (1 - cos t)/t^2, C = (t - sin t)/t^3 with series near 0."""
    t2 = theta * theta
    small = theta < 1e-3
    ts = np.where(small, 1.0, theta)
    A = np.where(small, 1 - t2 / 6 + t2 * t2 / 120, np.sin(ts) / ts)
    B = np.where(small, 0.5 - t2 / 24 + t2 * t2 / 720, (1 - np.cos(ts)) / (ts * ts))
    C = np.where(small, 1.0 / 6 - t2 / 120 + t2 * t2 / 5040, (ts - np.sin(ts)) / (ts ** 3))
    return A, B, C


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Rotation vector (..., 3) -> rotation matrix (..., 3, 3)."""
    phi = np.asarray(phi, dtype=float)
    theta = np.linalg.norm(phi, axis=-1)
    A, B, _ = _coeffs(theta)
    K = hat(phi)
    I = np.broadcast_to(np.eye(3), K.shape)
    return I + A[..., None, None] * K + B[..., None, None] * (K @ K)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of broadcastable (..., 3) arrays, without its axis handling (a solver's cost calls it
    a few times per evaluation on small arrays, where ``np.cross``'s overhead dominates)."""
    a, b = np.asarray(a), np.asarray(b)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) -> unit quaternion (..., 4) as (w, x, y, z), w >= 0."""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    # Shepperd: pick the largest of 4 candidates for the divisor.
    cand = np.stack([tr, m00, m11, m22], -1)
    k = np.argmax(cand, axis=-1)
    r = np.sqrt(np.maximum(1.0 + 2.0 * np.take_along_axis(cand, k[..., None], -1)[..., 0] - tr, 1e-300))
    s = 0.5 / r
    # the four candidates (rows: divisor from w, x, y, z), each distinct product computed once
    h = 0.5 * r
    a, b, c = (R[..., 2, 1] - R[..., 1, 2]) * s, (R[..., 0, 2] - R[..., 2, 0]) * s, (R[..., 1, 0] - R[..., 0, 1]) * s
    xy, xz, yz = (R[..., 0, 1] + R[..., 1, 0]) * s, (R[..., 0, 2] + R[..., 2, 0]) * s, (R[..., 1, 2] + R[..., 2, 1]) * s
    allq = np.empty(R.shape[:-2] + (4, 4))
    allq[..., 0, 0], allq[..., 0, 1], allq[..., 0, 2], allq[..., 0, 3] = h, a, b, c
    allq[..., 1, 0], allq[..., 1, 1], allq[..., 1, 2], allq[..., 1, 3] = a, h, xy, xz
    allq[..., 2, 0], allq[..., 2, 1], allq[..., 2, 2], allq[..., 2, 3] = b, xy, h, yz
    allq[..., 3, 0], allq[..., 3, 1], allq[..., 3, 2], allq[..., 3, 3] = c, xz, yz, h
    q = np.take_along_axis(allq, k[..., None, None].repeat(4, -1), -2)[..., 0, :]
    q = q * np.where(q[..., :1] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Quaternion (..., 4) as (w, x, y, z), normalised here -> (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) -> rotation vector with angle in [0, pi]."""
    q = np.asarray(q, dtype=float)
    q = q * np.where(q[..., :1] < 0, -1.0, 1.0)
    w = q[..., 0]
    v = q[..., 1:]
    n = np.linalg.norm(v, axis=-1)
    small = n < 1e-7
    ns = np.where(small, 1.0, n)
    # angle = 2 atan2(n, w); phi = angle * v / n; series 2/w (1 - n^2/(3 w^2)) near 0.
    # When n is small, |q| = 1 forces w close to 1, so w is safe to divide by there;
    # elsewhere use w = 1 so the unused branch cannot overflow.
    ws = np.where(small, w, 1.0)
    scale = np.where(small, 2.0 / ws * (1 - n * n / (3 * ws * ws)), 2.0 * np.arctan2(ns, w) / ns)
    return scale[..., None] * v


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) -> rotation vector (..., 3), angle in [0, pi]."""
    return quat_to_rotvec(matrix_to_quat(R))


def so3_right_jacobian_inv(phi: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) inverse right Jacobian of SO(3): ``log(exp(phi) exp(d)) = phi +
    J_r^{-1}(phi) d + O(d^2)``; ``I + hat(phi)/2 + c hat(phi)^2`` with ``c = 1/t^2 - (1 + cos t) /
    (2 t sin t) = 1/t^2 - cot(t/2) / (2t)``, finite for t < 2 pi (series ``1/12 + t^2/720`` below
    t = 1e-3; ``phi`` of angle above pi is the rotation's other exponential coordinate); the
    canonical rotation vector (angle <= pi) itself jumps at pi."""
    phi = np.asarray(phi, dtype=float)
    t = np.linalg.norm(phi, axis=-1)
    small = t < 1e-3
    ts = np.where(small, 1.0, t)
    c = np.where(small, 1.0 / 12 + t * t / 720, 1.0 / (ts * ts) - 1.0 / (np.tan(ts / 2) * 2 * ts))
    K = hat(phi)
    return np.eye(3) + 0.5 * K + c[..., None, None] * (K @ K)


def rotation_angle(R1: np.ndarray, R2: np.ndarray | None = None) -> np.ndarray:
    """Geodesic angle in [0, pi] of R1 (or of R1^T R2 when R2 is given), (...,)."""
    Rr = R1 if R2 is None else np.swapaxes(R1, -1, -2) @ R2
    q = matrix_to_quat(Rr)
    return 2.0 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))


def make_pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(..., 3, 3), (..., 3) -> (..., 4, 4)."""
    R = np.asarray(R, dtype=float)
    p = np.asarray(p, dtype=float)
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    X = np.zeros(shape + (4, 4))
    X[..., :3, :3] = R
    X[..., :3, 3] = p
    X[..., 3, 3] = 1.0
    return X


def se3_inverse(X: np.ndarray) -> np.ndarray:
    """Inverse of poses (..., 4, 4)."""
    X = np.asarray(X, dtype=float)
    Rt = np.swapaxes(X[..., :3, :3], -1, -2)
    return make_pose(Rt, -(Rt @ X[..., :3, 3:])[..., 0])


def se3_compose(X1: np.ndarray, X2: np.ndarray) -> np.ndarray:
    """X1 @ X2 for poses (..., 4, 4), broadcasting."""
    return np.asarray(X1, dtype=float) @ np.asarray(X2, dtype=float)


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """Twist (..., 6) ordered (rho, phi) -> pose (..., 4, 4)."""
    xi = np.asarray(xi, dtype=float)
    rho, phi = xi[..., :3], xi[..., 3:]
    theta = np.linalg.norm(phi, axis=-1)
    A, B, C = _coeffs(theta)
    K = hat(phi)
    K2 = K @ K
    I = np.broadcast_to(np.eye(3), K.shape)
    R = I + A[..., None, None] * K + B[..., None, None] * K2
    V = I + B[..., None, None] * K + C[..., None, None] * K2
    return make_pose(R, (V @ rho[..., None])[..., 0])


def se3_log(X: np.ndarray) -> np.ndarray:
    """Pose (..., 4, 4) -> twist (..., 6) ordered (rho, phi)."""
    X = np.asarray(X, dtype=float)
    phi = so3_log(X[..., :3, :3])
    theta = np.linalg.norm(phi, axis=-1)
    A, B, _ = _coeffs(theta)
    small = theta < 1e-3
    ts = np.where(small, 1.0, theta)
    # V^-1 = I - K/2 + D K^2, D = (1 - A/(2B)) / t^2, series 1/12 + t^2/720 near 0.
    D = np.where(small, 1.0 / 12 + theta ** 2 / 720, (1 - A / (2 * B)) / (ts * ts))
    K = hat(phi)
    I = np.broadcast_to(np.eye(3), K.shape)
    Vinv = I - 0.5 * K + D[..., None, None] * (K @ K)
    rho = (Vinv @ X[..., :3, 3:])[..., 0]
    return np.concatenate([rho, phi], -1)


def perturb(X: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """Right tangent perturbation X exp(eps), eps (..., 6) in the body frame."""
    return se3_compose(X, se3_exp(eps))


def pose_to_vec6(X: np.ndarray) -> np.ndarray:
    """Pose (..., 4, 4) -> (..., 6) = (position, rotation vector): the paper's 6D form."""
    X = np.asarray(X, dtype=float)
    return np.concatenate([X[..., :3, 3], so3_log(X[..., :3, :3])], -1)


def vec6_to_pose(u: np.ndarray) -> np.ndarray:
    """(..., 6) = (position, rotation vector) -> pose (..., 4, 4)."""
    u = np.asarray(u, dtype=float)
    return make_pose(so3_exp(u[..., 3:]), u[..., :3])


def pose_distance(X1: np.ndarray, X2: np.ndarray, gamma: float = 0.5) -> np.ndarray:
    """The paper's D_SE3 = gamma ||t1 - t2||_2 + (1 - gamma) ||phi1 - phi2||_1.

    ``phi`` is each pose's own rotation vector (as the paper writes it, not the
    relative rotation). Metres and radians; broadcasting (...,).
    """
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma}")
    u1, u2 = pose_to_vec6(X1), pose_to_vec6(X2)
    return gamma * np.linalg.norm(u1[..., :3] - u2[..., :3], axis=-1) + (1 - gamma) * np.abs(
        u1[..., 3:] - u2[..., 3:]
    ).sum(-1)


def random_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    """n rotations (n, 3, 3) uniform under the Haar measure (Shoemake's quaternion method)."""
    u1, u2, u3 = rng.random((3, n))
    q = np.stack(
        [
            np.sqrt(u1) * np.cos(2 * np.pi * u3),
            np.sqrt(1 - u1) * np.sin(2 * np.pi * u2),
            np.sqrt(1 - u1) * np.cos(2 * np.pi * u2),
            np.sqrt(u1) * np.sin(2 * np.pi * u3),
        ],
        -1,
    )
    return quat_to_matrix(q)


def haar_log_density_expcoords(phi: np.ndarray) -> np.ndarray:
    """log of the normalised Haar density (total mass 1) in exponential coordinates.

    For |phi| = t < pi: p(phi) = (1 - cos t) / (4 pi^2 t^2) = 2 (1 - cos t)/t^2 / (8 pi^2).
    """
    theta = np.linalg.norm(np.asarray(phi, dtype=float), axis=-1)
    _, B, _ = _coeffs(theta)  # B = (1 - cos t)/t^2
    return np.log(2.0 * B) - np.log(8 * np.pi ** 2)


def project_to_so3(M: np.ndarray) -> np.ndarray:
    """Nearest rotation (Frobenius) to (..., 3, 3) by SVD, det +1."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=float))
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.ones(U.shape[:-1])
    D[..., -1] = d
    return (U * D[..., None, :]) @ Vt


def orthonormality_error(R: np.ndarray) -> np.ndarray:
    """max |R^T R - I| per matrix plus |det R - 1|, (...,)."""
    R = np.asarray(R, dtype=float)
    E = np.swapaxes(R, -1, -2) @ R - np.eye(3)
    return np.abs(E).max(axis=(-1, -2)) + np.abs(np.linalg.det(R) - 1.0)
