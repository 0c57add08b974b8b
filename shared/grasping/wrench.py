"""Grasp wrench spaces and the Ferrari-Canny L1 epsilon quality.

Friction cones use the *textbook* linearisation: contact ``i`` with unit
outward surface normal ``n_i`` gets ``m = num_edges`` unnormalised force
vectors ::

    f_ij = -n_i + mu * (cos(2 pi j / m) * t1_i + sin(2 pi j / m) * t2_i),   j = 0 .. m-1

(``t1_i, t2_i`` orthonormal tangents), i.e. a cone of half-angle ``atan(mu)``
whose unit normal force component is 1. (Some public Simox forks build the
rim with ``cos(atan mu)`` for both terms, a 45 degree cone whatever ``mu``
is; that is not reproduced here.) Each force gives the wrench
``[f_ij ; torque_scale * (p_i - center) x f_ij]`` (6,), force first.

The L1 grasp wrench space is the convex hull of all the wrenches; the
Ferrari-Canny L1 epsilon is the distance from the origin to the hull's
boundary when the origin lies strictly inside, and 0.0 otherwise (degenerate
or flat hulls included). A grasp is force closure exactly when epsilon > 0.

Units: points and centres in metres, ``torque_scale`` in 1/m (so a torque
row is dimensionless like a force row); the soft-finger torsional friction
coefficient ``gamma`` in metres (|tau_n| <= gamma * f_n).

Everything is vectorised over leading batch dimensions; only the hull itself
(scipy qhull) is computed one grasp at a time.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls
from scipy.spatial import ConvexHull, QhullError

from shared.errors import InvalidInput

DEFAULT_MU = 0.35
DEFAULT_NUM_EDGES = 8
#: An origin closer than this to a facet plane (in wrench units) does not count as strictly inside.
INSIDE_TOLERANCE = 1e-9


def tangent_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangents ``t1, t2`` (..., 3) for unit ``normals`` (..., 3).

    ``t1`` is the normal crossed with the world axis least aligned with it,
    ``t2 = n x t1``, so ``(t1, t2, n)`` is right-handed. Deterministic and
    vectorised; pass explicit tangents to the wrench functions when a
    rotation-equivariant choice matters.
    """
    n = np.asarray(normals, dtype=float)
    axis_index = np.argmin(np.abs(n), axis=-1)
    axis = np.zeros_like(n)
    np.put_along_axis(axis, axis_index[..., None], 1.0, axis=-1)
    t1 = np.cross(n, axis)
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    t2 = np.cross(n, t1)
    return t1, t2


def cone_edges(
    normals: np.ndarray,
    mu: float = DEFAULT_MU,
    num_edges: int = DEFAULT_NUM_EDGES,
    tangents: np.ndarray | None = None,
) -> np.ndarray:
    """Friction-cone edge forces (..., n, m, 3) for unit outward ``normals`` (..., n, 3).

    ``f_ij = -n_i + mu (cos(2 pi j/m) t1_i + sin(2 pi j/m) t2_i)``, unnormalised.
    ``tangents`` (..., n, 3) optionally gives ``t1`` (projected onto the
    tangent plane and normalised); otherwise :func:`tangent_basis` is used.
    With ``mu == 0`` every edge is the pure normal force ``-n_i``.
    """
    n = np.asarray(normals, dtype=float)
    if tangents is None:
        t1, t2 = tangent_basis(n)
    else:
        t1 = np.asarray(tangents, dtype=float)
        t1 = t1 - np.sum(t1 * n, axis=-1, keepdims=True) * n
        t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
        t2 = np.cross(n, t1)
    angles = 2.0 * np.pi * np.arange(num_edges) / num_edges
    c, s = np.cos(angles), np.sin(angles)
    return -n[..., None, :] + mu * (c[:, None] * t1[..., None, :] + s[:, None] * t2[..., None, :])


def contact_wrenches(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    mu: float = DEFAULT_MU,
    num_edges: int = DEFAULT_NUM_EDGES,
    torque_scale: float = 1.0,
    *,
    soft_gamma: float | None = None,
    tangents: np.ndarray | None = None,
) -> np.ndarray:
    """Wrenches (..., n * k, 6) of contacts ``points``/``normals`` (..., n, 3) about ``center`` (..., 3).

    ``k = num_edges`` for point contacts with friction. With ``soft_gamma``
    (metres) the soft-finger model adds, per contact, the two pure normal
    forces carrying the extreme torsional moments ``-n_i`` with torque
    ``(p_i - c) x (-n_i) +- gamma n_i`` (so ``k = num_edges + 2``).
    Rows are ``[f ; torque_scale * torque]``. Batch dimensions broadcast.
    """
    p = np.asarray(points, dtype=float)
    n = np.asarray(normals, dtype=float)
    c = np.asarray(center, dtype=float)
    forces = cone_edges(n, mu, num_edges, tangents)  # (..., n, m, 3)
    r = (p - c[..., None, :])[..., None, :]  # (..., n, 1, 3)
    torques = np.cross(r, forces)
    if soft_gamma is not None:
        fn = np.broadcast_to(-n[..., None, :], n.shape[:-1] + (2, 3))
        sign = np.array([1.0, -1.0])[:, None]
        t_soft = np.cross(r, fn) + soft_gamma * sign * n[..., None, :]
        forces = np.concatenate([forces, fn], axis=-2)
        torques = np.concatenate([torques, t_soft], axis=-2)
    w = np.concatenate([forces, torque_scale * torques], axis=-1)
    return w.reshape(w.shape[:-3] + (-1, 6))


def _simplex_6d() -> np.ndarray:
    """Vertices (7, 6) of a regular simplex with circumradius 1 centred at the origin."""
    e = np.eye(7) - 1.0 / 7.0
    basis = np.linalg.svd(e)[2][:6]  # orthonormal basis of the sum-zero subspace of R^7
    v = e @ basis.T
    return v / np.linalg.norm(v, axis=1, keepdims=True)


_SIMPLEX = _simplex_6d()


def in_hull(wrenches: np.ndarray, point: np.ndarray, tol: float = 1e-10) -> bool:
    """Whether ``point`` (6,) lies in the closed hull of ``wrenches`` (k, 6).

    Non-negative least squares on ``[W^T; 1^T] x = [point; 1]``, ``x >= 0`` (Lawson-Hanson, ~60
    microseconds for 64 wrenches): the residual is 0 exactly when ``point`` is a convex combination.
    """
    w = np.asarray(wrenches, dtype=float)
    return _in_hull_system(w, tol)(np.asarray(point, dtype=float))


def _in_hull_system(w: np.ndarray, tol: float):
    """:func:`in_hull` of the wrenches ``w`` (k, 6) as a function of the point, the NNLS matrix and the
    residual bound built once (the same arithmetic as one call per point)."""
    A = np.vstack([w.T, np.ones(len(w))])
    bound = tol * (1.0 + float(np.abs(w).max()))
    b = np.ones(len(A))

    def inside(point: np.ndarray) -> bool:
        b[:-1] = point
        _, residual = nnls(A, b)
        return bool(residual <= bound)

    return inside


def strictly_contains_origin(wrenches: np.ndarray, margin: float = 1e-7) -> bool:
    """Force-closure test without a hull: the regular simplex of circumradius ``margin`` around the
    origin lies in ``conv(wrenches)``.

    True whenever epsilon >= ``margin``, False whenever epsilon < ``margin / 6`` (the simplex's
    inradius); up to 7 NNLS solves, and usually 1 for a set that misses the origin.
    """
    w = np.asarray(wrenches, dtype=float)
    if w.ndim != 2 or w.shape[1] != 6 or len(w) < 7:
        return False
    inside = _in_hull_system(w, 1e-10)
    return all(inside(margin * v) for v in _SIMPLEX)


def hull_epsilon(wrenches: np.ndarray) -> float:
    """Distance (wrench units) from the origin to the boundary of ``conv(wrenches (k, 6))``.

    0.0 when the origin is not strictly inside (by :data:`INSIDE_TOLERANCE`), and when the hull is
    degenerate: fewer than 7 points, or points spanning less than 6 dimensions (checked by SVD,
    relative tolerance 1e-9), or a qhull failure. Full-dimensional sets are hulled with qhull's
    joggle ("QJ", deterministic): wrench sets of contact patches are highly degenerate (many
    co-hyperplanar points) and joggling halves qhull's time; it moves the result by ~1e-11.
    """
    w = np.asarray(wrenches, dtype=float)
    if w.ndim != 2 or w.shape[1] != 6:
        raise InvalidInput(f"wrenches must be (k, 6), got {w.shape}")
    if len(w) < 7 or not np.all(np.isfinite(w)):
        return 0.0
    centred = w - w.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if s[0] <= 0 or s[-1] <= 1e-9 * s[0]:
        return 0.0
    if not in_hull(w, np.zeros(6)):  # cheap exact rejection before the hull
        return 0.0
    try:
        hull = ConvexHull(w, qhull_options="QJ")
    except (QhullError, ValueError):
        return 0.0
    # equations: unit normal a, offset b with a.x + b <= 0 inside; origin distance to the plane is -b.
    dist = -hull.equations[:, -1]
    eps = float(dist.min())
    return eps if eps > INSIDE_TOLERANCE else 0.0


def _check_contacts(points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(points, dtype=float)
    n = np.asarray(normals, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or n.shape != p.shape:
        raise InvalidInput(f"points and normals must both be (n, 3), got {p.shape} and {n.shape}")
    norms = np.linalg.norm(n, axis=1)
    if len(n) and (not np.all(np.isfinite(p)) or np.any(np.abs(norms - 1.0) > 1e-3)):
        raise InvalidInput("normals must be finite unit vectors and points finite")
    return p, n / np.where(norms > 0, norms, 1.0)[:, None]


def epsilon_l1(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    mu: float = DEFAULT_MU,
    num_edges: int = DEFAULT_NUM_EDGES,
    torque_scale: float = 1.0,
    *,
    soft_gamma: float | None = None,
    tangents: np.ndarray | None = None,
) -> float:
    """Ferrari-Canny L1 epsilon of point contacts with Coulomb friction.

    Parameters
    ----------
    points, normals : (n, 3) float
        Contact points (metres) and unit *outward* surface normals, in one frame.
    center : (3,) float
        Torque reference (normally the centre of mass), same frame, metres.
    mu : float
        Coulomb friction coefficient (cone half-angle ``atan(mu)``).
    num_edges : int
        Edges ``m`` of each linearised cone, ``f_ij`` as in the module docstring.
    torque_scale : float
        Factor (1/m) on the torque rows; quality uses ``1 / max_radius``.
    soft_gamma : float, optional
        Torsional friction coefficient (metres) for the soft-finger model.
    tangents : (n, 3) float, optional
        ``t1`` per contact (the cone discretisation's phase).

    Returns
    -------
    float
        Distance from the origin to the boundary of the convex hull of all
        ``[f_ij ; torque_scale (p_i - center) x f_ij]``, or 0.0 when the
        origin is not strictly inside (degenerate or flat hulls included).
    """
    p, n = _check_contacts(points, normals)
    if len(p) == 0:
        return 0.0
    if num_edges < 1 or mu < 0:
        raise InvalidInput(f"need num_edges >= 1 and mu >= 0, got {num_edges} and {mu}")
    w = contact_wrenches(p, n, center, mu, num_edges, torque_scale, soft_gamma=soft_gamma, tangents=tangents)
    return hull_epsilon(w)


def force_closure(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    mu: float = DEFAULT_MU,
    num_edges: int = DEFAULT_NUM_EDGES,
    torque_scale: float = 1.0,
    *,
    soft_gamma: float | None = None,
    tangents: np.ndarray | None = None,
) -> bool:
    """True when the origin is strictly inside the grasp wrench space (arguments as :func:`epsilon_l1`)."""
    return (
        epsilon_l1(
            points, normals, center, mu, num_edges, torque_scale, soft_gamma=soft_gamma, tangents=tangents
        )
        > 0.0
    )
