"""Known answers and invariants of the L1 grasp wrench space (shared.grasping.wrench)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from shared.errors import InvalidInput
from shared.grasping.wrench import contact_wrenches, epsilon_l1, force_closure, hull_epsilon

SETTINGS = settings(max_examples=40, deadline=None)
seeds = st.integers(0, 2**32 - 1)


def _axis_contacts(radius: float):
    """Six contacts at +-x, +-y, +-z on a sphere of ``radius`` centred at the origin."""
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    # t1 = a coordinate axis orthogonal to n, so the four cone edges point along signed axes.
    tangents = np.roll(axes, 1, axis=1)
    return radius * axes, axes.copy(), tangents


def _support_min(wrenches: np.ndarray, rng: np.random.Generator, n: int = 20000) -> float:
    """Smallest support value max_w u.w over ``n`` random unit directions u (an upper bound of epsilon)."""
    u = rng.standard_normal((n, 6))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return float((u @ wrenches.T).max(axis=1).min())


@pytest.mark.parametrize(("radius", "torque_scale", "mu"), [(1.0, 1.0, 0.35), (0.05, 20.0, 0.35),
                                                           (0.04, 10.0, 0.5), (0.1, 2.0, 0.2)])
def test_six_symmetric_contacts_on_sphere_match_hand_value(radius, torque_scale, mu):
    r"""Six contacts at the signed axes of a sphere, 4 cone edges: epsilon = c / sqrt(3), c = k r mu.

    Derivation. Contact i sits at ``p = r n`` with ``n`` a signed axis (the sphere's outward normal).
    With t1 a coordinate axis the 4 edges are ``f = -n + mu t`` with ``t`` the four signed axes
    orthogonal to ``n``, and the torque is ``k (p x f) = k r mu (n x t)`` (``n x n = 0``). So every
    wrench is ``(-n + mu t, c (n x t))`` with ``c = k r mu``, and ``(n, t, n x t)`` runs once over
    the 24 right-handed frames of signed axes: the wrench set is the orbit of ``(-e1 + mu e2, c e3)``
    under the rotation group of the cube acting on force and torque alike.

    * Origin inside: the four edges of one contact average to ``(-n, 0)`` and the two frames with
      the same ``n x t = e`` and opposite ``(n, t)`` average to ``(0, c e)``; so the hull contains the
      6-D cross-polytope with vertices ``(+-e_i, 0)``, ``(0, +-c e_i)``, whose centre is the origin:
      force closure, and epsilon >= its inradius ``c / sqrt(3 (1 + c^2))``.
    * Nearest facet: take ``u = (0, (1, 1, 1) / sqrt 3)``. Then ``u . w = c (n x t) . (1,1,1)/sqrt 3``
      is ``+c/sqrt 3`` for the 12 frames with ``n x t`` a positive axis and ``-c/sqrt 3`` for the other
      12, so the hyperplane ``u . w = c / sqrt 3`` supports the hull and touches it in 12 wrenches
      spanning a 5-flat (a facet) at distance ``c / sqrt 3`` from the origin: epsilon <= c / sqrt 3.
    * For small ``c`` (torque-limited grasps) no direction does better: any force component ``a``
      in ``u = (a, b)`` raises the support of the 12 wrenches with ``n x t`` along b's largest axis by
      at least ``sqrt((1 + mu^2) / 2) |a_perp|`` (first order) while ``|b|`` shrinks only to second
      order. The test checks this last step independently: no sampled direction has a support
      below the value.

    Hence epsilon = c / sqrt 3, e.g. 0.35 / sqrt 3 = 0.20207 for k r = 1, mu = 0.35.
    """
    points, normals, tangents = _axis_contacts(radius)
    c = torque_scale * radius * mu
    expected = c / np.sqrt(3.0)
    eps = epsilon_l1(points, normals, np.zeros(3), mu=mu, num_edges=4, torque_scale=torque_scale,
                     tangents=tangents)
    assert eps == pytest.approx(expected, rel=1e-8)
    assert force_closure(points, normals, np.zeros(3), mu=mu, num_edges=4, torque_scale=torque_scale,
                         tangents=tangents)
    w = contact_wrenches(points, normals, np.zeros(3), mu, 4, torque_scale, tangents=tangents)
    assert _support_min(w, np.random.default_rng(0)) >= eps - 1e-12
    u = np.array([0, 0, 0, 1, 1, 1]) / np.sqrt(3.0)
    assert (w @ u).max() == pytest.approx(expected, rel=1e-12)


def test_known_value_with_default_tangents_and_textbook_cone():
    """The default tangent basis also puts 4 edges on signed axes here; the cone is the textbook one."""
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    assert epsilon_l1(axes, axes, np.zeros(3), mu=0.35, num_edges=4) == pytest.approx(0.35 / np.sqrt(3))
    # A Simox-style cos(atan mu) rim would make every edge's tangential part as long as its normal
    # part; ours keeps |tangential| / |normal| = mu.
    w = contact_wrenches(axes[:1], axes[:1], np.zeros(3), mu=0.35, num_edges=8)
    f = w[:, :3]
    normal_part = -f @ axes[0]
    tangential = np.linalg.norm(f + normal_part[:, None] * axes[0], axis=1)
    np.testing.assert_allclose(normal_part, 1.0)
    np.testing.assert_allclose(tangential, 0.35)


@SETTINGS
@given(seed=seeds, num=st.integers(2, 8))
def test_frictionless_contacts_on_a_sphere_never_force_closure(seed, num):
    """mu = 0 on a sphere: every normal passes through the centre, so no torque at all (flat hull)."""
    rng = np.random.default_rng(seed)
    n = rng.standard_normal((num, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert epsilon_l1(0.03 * n, n, np.zeros(3), mu=0.0) == 0.0


@SETTINGS
@given(seed=seeds, mu=st.sampled_from([0.0, 0.35, 1.0]))
def test_two_contacts_never_force_closure(seed, mu):
    """Two contacts (frictionless or not) cannot resist a torque about the line through them."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-0.05, 0.05, (2, 3))
    n = rng.standard_normal((2, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    center = rng.uniform(-0.05, 0.05, 3)
    assert epsilon_l1(p, n, center, mu=mu, torque_scale=20.0) == 0.0
    assert not force_closure(p, n, center, mu=mu, torque_scale=20.0)


@SETTINGS
@given(seed=seeds, num=st.integers(1, 12), mu=st.sampled_from([0.1, 0.35, 0.8]))
def test_contacts_all_on_one_side_never_force_closure(seed, num, mu):
    """Normals within a cap around v whose friction cones all push along -v: no force along +v."""
    rng = np.random.default_rng(seed)
    v = Rotation.random(random_state=rng.integers(2**31)).apply([0.0, 0.0, 1.0])
    # every edge f = -n + mu t has f.v < 0 when n.v > sin(atan mu)
    min_cos = np.sin(np.arctan(mu)) + 1e-3
    cos = rng.uniform(min_cos, 1.0, num)
    phi = rng.uniform(0, 2 * np.pi, num)
    local = np.stack([np.sqrt(1 - cos**2) * np.cos(phi), np.sqrt(1 - cos**2) * np.sin(phi), cos], axis=1)
    R = Rotation.align_vectors([v], [[0.0, 0.0, 1.0]])[0]
    n = R.apply(local)
    p = rng.uniform(-0.05, 0.05, (num, 3))  # anywhere: the force argument does not need a sphere
    assert epsilon_l1(p, n, np.zeros(3), mu=mu, torque_scale=10.0) == 0.0


def _random_grasp(rng: np.random.Generator, num: int):
    """``num`` contacts on a random ellipsoid around ``center`` with outward normals and tangents."""
    axes = rng.uniform(0.02, 0.06, 3)
    d = rng.standard_normal((num, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    p = d * axes
    n = p / axes**2
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t = np.cross(n, rng.standard_normal((num, 3)))
    center = rng.uniform(-0.005, 0.005, 3)
    return p, n, t, center


@SETTINGS
@given(seed=seeds, num=st.integers(3, 6))
def test_epsilon_invariant_under_rotation_about_centre(seed, num):
    rng = np.random.default_rng(seed)
    p, n, t, c = _random_grasp(rng, num)
    R = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
    eps = epsilon_l1(p, n, c, torque_scale=25.0, tangents=t)
    eps_rot = epsilon_l1((p - c) @ R.T + c, n @ R.T, c, torque_scale=25.0, tangents=t @ R.T)
    assert eps_rot == pytest.approx(eps, rel=1e-6, abs=1e-9)


@SETTINGS
@given(seed=seeds, num=st.integers(3, 6), s=st.floats(0.1, 10.0))
def test_epsilon_scaling_with_torque_scale(seed, num, s):
    """diag(1, s) maps the hull: min(1, s) eps(k) <= eps(s k) <= max(1, s) eps(k);
    scaling the contact geometry by s about the centre with torque_scale k / s changes nothing."""
    rng = np.random.default_rng(seed)
    p, n, t, c = _random_grasp(rng, num)
    k = 20.0
    eps = epsilon_l1(p, n, c, torque_scale=k, tangents=t)
    eps_s = epsilon_l1(p, n, c, torque_scale=s * k, tangents=t)
    assert min(1.0, s) * eps - 1e-9 <= eps_s <= max(1.0, s) * eps + 1e-9
    eps_geom = epsilon_l1(c + s * (p - c), n, c, torque_scale=k / s, tangents=t)
    assert eps_geom == pytest.approx(eps, rel=1e-6, abs=1e-10)


def test_epsilon_linear_in_torque_scale_when_torque_limited():
    points, normals, tangents = _axis_contacts(0.05)
    values = [epsilon_l1(points, normals, np.zeros(3), num_edges=4, torque_scale=k, tangents=tangents)
              for k in (1.0, 2.0, 4.0, 8.0)]
    np.testing.assert_allclose(np.array(values) / values[0], [1, 2, 4, 8], rtol=1e-9)


def test_soft_finger_makes_an_antipodal_pair_force_closure():
    p = np.array([[0.03, 0, 0], [-0.03, 0, 0]])
    n = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    assert not force_closure(p, n, np.zeros(3), torque_scale=1 / 0.03)
    eps = epsilon_l1(p, n, np.zeros(3), torque_scale=1 / 0.03, soft_gamma=0.005)
    assert eps > 0.0
    # more torsional friction, more quality
    assert epsilon_l1(p, n, np.zeros(3), torque_scale=1 / 0.03, soft_gamma=0.01) > eps


def test_batched_wrenches_match_single():
    rng = np.random.default_rng(3)
    grasps = [_random_grasp(rng, 4) for _ in range(5)]
    P = np.stack([g[0] for g in grasps])
    N = np.stack([g[1] for g in grasps])
    C = np.stack([g[3] for g in grasps])
    W = contact_wrenches(P, N, C, 0.35, 8, 20.0)
    assert W.shape == (5, 32, 6)
    for i, g in enumerate(grasps):
        np.testing.assert_allclose(W[i], contact_wrenches(g[0], g[1], g[3], 0.35, 8, 20.0))


def test_degenerate_and_bad_input():
    assert hull_epsilon(np.zeros((10, 6))) == 0.0
    assert hull_epsilon(np.ones((3, 6))) == 0.0
    assert epsilon_l1(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(3)) == 0.0
    with pytest.raises(InvalidInput):
        epsilon_l1(np.zeros((2, 3)), np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(InvalidInput):
        epsilon_l1(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(3))  # zero normals
    with pytest.raises(InvalidInput):
        epsilon_l1(np.zeros((1, 3)), np.array([[0, 0, 1.0]]), np.zeros(3), mu=-1)


@SETTINGS
@given(seed=seeds, num=st.integers(2, 5))
def test_fast_force_closure_test_agrees_with_the_hull(seed, num):
    from shared.grasping.wrench import strictly_contains_origin

    rng = np.random.default_rng(seed)
    p, n, t, c = _random_grasp(rng, num)
    w = contact_wrenches(p, n, c, 0.35, 8, 25.0, tangents=t)
    eps = hull_epsilon(w)
    fast = strictly_contains_origin(w)
    if eps >= 1e-7:
        assert fast
    if eps == 0.0:
        assert not fast
