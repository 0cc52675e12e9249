"""The arm on a moving base: the Newton-Euler projection and the reaction on the body."""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest

from cam_cosim_fmus.models import arm_base as ab
from cam_cosim_fmus.models import cable_manipulator as cm

P = cm.DEFAULT_ARM
AT_REST = ((0.0, 0.0, -P.g), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _random_base(rng, scale=1.0):
    return tuple(tuple(rng.uniform(-scale, scale) * (10.0 if i == 0 else 1.0)
                       for _ in range(3)) for i in range(4))


def _lhs(q, dq, ddq, base):
    """The joints' Newton-Euler left-hand sides, ddq included (moments about the joints)."""
    (r1, f1, h1), (r2, f2, h2) = ab._link_terms(q, dq, ddq, P, base)
    p2 = (-P.l1 * math.sin(q[0]), 0.0, -P.l1 * math.cos(q[0]))
    m1 = np.add(np.add(ab.cross(r1, f1), h1), np.add(ab.cross(r2, f2), h2))[1]
    rel = tuple(np.subtract(r2, p2))
    m2 = np.add(ab.cross(rel, f2), h2)[1]
    return np.array([m1, m2])


def test_at_rest_the_projection_is_the_planar_model():
    rng = random.Random(1)
    for _ in range(100):
        q = (rng.uniform(-3, 3), rng.uniform(-3, 3))
        dq = (rng.uniform(-5, 5), rng.uniform(-5, 5))
        ddq = (rng.uniform(-50, 50), rng.uniform(-50, 50))
        (m11, m12), (_, m22) = cm.inertia_matrix(q, P)
        c = np.array(cm.coriolis_matrix(q, dq, P)) @ np.array(dq)
        planar = np.array([[m11, m12], [m12, m22]]) @ np.array(ddq) + c + \
            np.array(cm.gravity_vector(q, P))
        np.testing.assert_allclose(_lhs(q, dq, ddq, AT_REST), planar, rtol=1e-12, atol=1e-12)
        assert ab.base_forces(q, dq, P, AT_REST) == (0.0, 0.0)


def test_base_forces_are_what_the_moving_base_adds_and_do_not_depend_on_ddq():
    rng = random.Random(2)
    for _ in range(100):
        q = (rng.uniform(-3, 3), rng.uniform(-3, 3))
        dq = (rng.uniform(-5, 5), rng.uniform(-5, 5))
        ddq = (rng.uniform(-50, 50), rng.uniform(-50, 50))
        base = _random_base(rng)
        extra = _lhs(q, dq, ddq, base) - _lhs(q, dq, ddq, AT_REST)
        np.testing.assert_allclose(-extra, ab.base_forces(q, dq, P, base), rtol=1e-10,
                                   atol=1e-12)


def test_a_uniformly_accelerated_base_is_a_change_of_gravity():
    # Equivalence principle: accelerating the base by a is gravity g - a.
    q, dq = (0.7, -0.4), (1.0, 2.0)
    a = (1.5, 0.0, 3.0)
    accelerated = ab.base_forces(q, dq, P, ((0.0, 0.0, -P.g), a, (0, 0, 0), (0, 0, 0)))
    heavier = dataclasses.replace(P, g=P.g + 3.0)
    tilted = ((-1.5, 0.0, -P.g - 3.0), (0, 0, 0), (0, 0, 0), (0, 0, 0))
    np.testing.assert_allclose(accelerated, ab.base_forces(q, dq, P, tilted), rtol=1e-12)
    # the z part alone is exactly a heavier arm
    g_only = ab.base_forces(q, dq, P, ((0.0, 0.0, -P.g), (0, 0, 3.0), (0, 0, 0), (0, 0, 0)))
    expected = np.subtract(cm.gravity_vector(q, P), cm.gravity_vector(q, heavier))
    np.testing.assert_allclose(g_only, expected, rtol=1e-12)


def test_the_hanging_arm_weighs_on_the_body_and_a_swung_one_twists_it():
    force, moment = ab.reaction_wrench((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), P, AT_REST)
    assert force == pytest.approx((0.0, 0.0, -(P.m1 + P.m2) * P.g))
    assert moment == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)
    # held still at q1 = 90 deg (pointing along -x): the weight pulls body's x-z plane
    # about +y by (m1 lc1 + m2 l1 + m2 lc2) g ... seen from the body: moment -r x W
    force, moment = ab.reaction_wrench((math.pi / 2, 0.0), (0.0, 0.0), (0.0, 0.0), P, AT_REST)
    lever = P.m1 * P.lc1 + P.m2 * (P.l1 + P.lc2)
    assert moment[1] == pytest.approx(-lever * P.g)   # link along -x, weight -z: r x W = -|r| W y
    assert moment[0] == pytest.approx(0.0, abs=1e-12) and moment[2] == pytest.approx(0.0, abs=1e-12)


def test_the_reaction_balances_the_links_momentum():
    """Body on links = d(momentum)/dt - weight: checked against finite differences of the
    links' linear and angular momentum along a trajectory of a base at rest, in zero g."""
    zero_g = ((0.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0), (0, 0, 0))
    rng = random.Random(3)
    q, dq, ddq = (0.3, 0.8), (1.2, -0.7), (rng.uniform(-9, 9), rng.uniform(-9, 9))
    eps = 1e-6

    def momenta(t):
        qq = (q[0] + dq[0] * t + 0.5 * ddq[0] * t * t, q[1] + dq[1] * t + 0.5 * ddq[1] * t * t)
        vv = (dq[0] + ddq[0] * t, dq[1] + ddq[1] * t)
        kin = ab.link_kinematics(qq, vv, (0.0, 0.0), P)
        lin = np.zeros(3)
        ang = np.zeros(3)
        for (r, v, _, d, dth, _), m, inertia in zip(kin, (P.m1, P.m2), (P.I1, P.I2)):
            lin += m * np.array(v)
            ang += np.cross(r, m * np.array(v)) + inertia * np.array([0.0, dth, 0.0])
        return lin, ang

    (l0, a0), (l1, a1) = momenta(-eps), momenta(eps)
    force, moment = ab.reaction_wrench(q, dq, ddq, P, zero_g)
    np.testing.assert_allclose(-np.array(force), (l1 - l0) / (2 * eps), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(-np.array(moment), (a1 - a0) / (2 * eps), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("rigid", [False, True])
def test_a_step_on_a_base_at_rest_is_the_planar_step(rigid):
    p = dataclasses.replace(P, rigid=rigid)
    x = cm.equilibrium_state(0.4, -0.3, p)
    planar = cm.step(x, 1.0, -0.5, 0.2, 0.1, 1e-3, p)
    moving = cm.step(x, 1.0, -0.5, 0.2, 0.1, 1e-3, p, base=AT_REST)
    np.testing.assert_allclose(moving[0], planar[0], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(moving[1], planar[1], rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("rigid", [True, False])
def test_the_scalar_forms_equal_the_vector_forms(rigid):
    """The FMU's scalar code and the readable vector algebra are two derivations of the
    same equations; the monolithic reference model uses the vector one."""
    p = dataclasses.replace(P, rigid=rigid, lc1=0.07, lc2=0.13, l1=0.25)
    rng = random.Random(7)
    for _ in range(300):
        q = (rng.uniform(-3, 3), rng.uniform(-3, 3))
        dq = (rng.uniform(-5, 5), rng.uniform(-5, 5))
        ddq = (rng.uniform(-50, 50), rng.uniform(-50, 50))
        tau_ext = (rng.uniform(-2, 2), rng.uniform(-2, 2))
        base = _random_base(rng, scale=3.0)
        np.testing.assert_allclose(ab.base_forces(q, dq, p, base),
                                   ab.base_forces_vector(q, dq, p, base), rtol=1e-12,
                                   atol=1e-12)
        fast, slow = (ab.reaction_wrench(q, dq, ddq, p, base, tau_ext),
                      ab.reaction_wrench_vector(q, dq, ddq, p, base, tau_ext))
        np.testing.assert_allclose(np.concatenate(fast), np.concatenate(slow), rtol=1e-12,
                                   atol=1e-12)
