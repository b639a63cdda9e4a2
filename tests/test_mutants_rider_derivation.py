"""rider/derivation.py re-derived from a cold cache: the sympy Lagrangian's
M, B and C + G against rider/equations.py's hand-written closed forms at
random states and yaw, and its Jacobi integral conserved along the motion at
speed in a steady turn and equal to rider/equations.py's energy at standstill.

``split`` and ``equations_of_motion`` are memoized (``functools.lru_cache``),
and mutmut forks each mutant's run from a process that has already run the
derivation (docs/testing.md, Scores); the fixture empties both caches first,
so a changed position, energy or substitution shows. The fresh derivation
stays in the cache, where test_rider_equations.py's fixture and
test_independent_references.py find it (in the suite this file comes first,
so the derivation is not done twice)."""

from __future__ import annotations

import numpy as np
import pytest

sp = pytest.importorskip("sympy")

from bikebot_drake.params import BikebotParams  # noqa: E402
from bikebot_drake.plant import equations as eq  # noqa: E402
from bikebot_drake.rider import derivation as d  # noqa: E402
from bikebot_drake.rider import equations as req  # noqa: E402

#: no flywheel: the derivation has none (BikebotRiderPlant adds it as BikebotPlant does)
P = BikebotParams().replace(I_z=0.0, m_h=35.0, l_s=0.12, h_h=0.45)
ARGS = (d.qb, d.qh, d.qbd, d.qhd, d.v, d.w, d.steer, d.yaw)


# The cheap checks first (mutmut stops a mutant's run at its first failure): a changed
# rotation or point otherwise reaches the sympy derivation, whose expressions then no
# longer simplify and take many times the 2 s of the true one.


def _num(m, values):
    return np.array(m.subs(values).evalf(), dtype=float)


@pytest.mark.parametrize("rot, axis", [(d._Rz, 2), (d._Rx, 0)])
def test_the_rotations_are_proper_and_turn_about_their_axis(rot, axis):
    for x in (0.7, -2.1):
        R = np.array(rot(sp.Float(x)).evalf(), dtype=float)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
        e = np.eye(3)
        np.testing.assert_allclose(R @ e[axis], e[axis], atol=1e-15)
        # right-handed: the next axis turns by +x towards the one after it
        nxt, after = e[(axis + 1) % 3], e[(axis + 2) % 3]
        np.testing.assert_allclose(R @ nxt, np.cos(x) * nxt + np.sin(x) * after, atol=1e-14)


def test_the_points_are_where_the_geometry_puts_them():
    rG, rH = d.positions()
    rng = np.random.default_rng(2)
    geometry = {d.l_b: 0.4, d.h_b: 0.5, d.l_s: 0.2, d.h_s: 0.8, d.h_h: 0.45, d.X: 1.5, d.Y: -0.7}
    Xv, Yv = 1.5, -0.7
    upright = {**geometry, d.phi_b: 0, d.phi_h: 0, d.psi: 0}
    np.testing.assert_allclose(_num(rG, upright).ravel(), [Xv + 0.4, Yv, -0.5], atol=1e-15)
    np.testing.assert_allclose(_num(rH, upright).ravel(), [Xv + 0.2, Yv, -0.8 - 0.45], atol=1e-15)
    for _ in range(2):
        b, h, y = rng.uniform(-1.2, 1.2, 3)
        at = {**geometry, d.phi_b: b, d.phi_h: h, d.psi: y}
        g, hh = _num(rG, at).ravel() - [Xv, Yv, 0], _num(rH, at).ravel() - [Xv, Yv, 0]
        # B = N yawed by psi about Z (down), then rolled by phi_b about the new x: its
        # axes are ex, ey_b, ez_b; the trunk's rod lies along -z of the frame rolled by
        # phi_b + phi_h
        down = np.array([0.0, 0.0, 1.0])
        ex, ey = np.array([np.cos(y), np.sin(y), 0]), np.array([-np.sin(y), np.cos(y), 0])
        ez_b = np.cross(ex, np.cos(b) * ey + np.sin(b) * down)
        ez_a = np.cross(ex, np.cos(b + h) * ey + np.sin(b + h) * down)
        np.testing.assert_allclose(g, 0.4 * ex - 0.5 * ez_b, atol=1e-14)
        seat = 0.2 * ex - 0.8 * ez_b
        rod = -0.45 * ez_a
        np.testing.assert_allclose(hh - seat, rod, atol=1e-14)


def _energy(expr):
    """T or V in plain symbols, as a function of (state..., params...)."""
    return sp.lambdify(ARGS + tuple(d.PARAM_SYMBOLS.values()), d._to_symbols(expr), "numpy")


def test_the_energies_are_those_of_the_two_masses_and_the_roll_inertia():
    # T and V (before Lagrange's equations, which take seconds when they do not simplify)
    # against the point masses' speeds by central differences of their numeric positions
    # along the motion (X' = v cos psi, Y' = v sin psi, psi' = w, q' given), and V against
    # rider/equations.py's energy (gravity and the trail's support-line shift)
    T, V = _energy(d.kinetic_energy()), _energy(d.potential_energy())
    fns = (d.phi_b, d.phi_h, d.psi, d.X, d.Y)
    plain = sp.symbols("b h y X Y")
    pos = sp.lambdify(
        (*plain, *d.PARAM_SYMBOLS.values()),
        [r.xreplace(dict(zip(fns, plain, strict=True))) for r in d.positions()],
    )
    values = tuple(getattr(P, name) for name in d.PARAM_SYMBOLS)
    rng = np.random.default_rng(4)
    for _ in range(3):
        speed, steer, roll, trunk, rb, rh, yaw = _sample(rng)
        w = rng.uniform(-0.8, 0.8)

        def at(dt):
            q = (
                roll + rb * dt,
                trunk + rh * dt,
                yaw + w * dt,
                speed * np.cos(yaw) * dt,
                speed * np.sin(yaw) * dt,
            )
            return [np.array(r, dtype=float).ravel() for r in pos(*q, *values)]

        dt = 1e-6
        (gp, hp), (gm, hm) = at(dt), at(-dt)
        vG, vH = (gp - gm) / (2 * dt), (hp - hm) / (2 * dt)
        want = 0.5 * P.m_b * vG @ vG + 0.5 * P.J_b * rb**2 + 0.5 * P.m_h * vH @ vH
        state = (roll, trunk, rb, rh, speed, w, steer, yaw)
        assert T(*state, *values) == pytest.approx(want, rel=1e-8)
        x = np.zeros(11)
        x[5], x[6], x[9] = steer, roll, trunk  # at rest: req.energy is V alone
        assert V(*state, *values) == pytest.approx(req.energy(P, x), rel=1e-12)


ALL_ARGS = ARGS + tuple(d.PARAM_SYMBOLS.values())
VALUES = tuple(getattr(P, name) for name in d.PARAM_SYMBOLS)


@pytest.fixture(scope="module")
def derived():
    """M, C, G, B as one numeric function of the state, derived from a cold cache
    after the parts it is made of are checked (a broken part fails here in
    milliseconds instead of in seconds of sympy that no longer simplifies)."""
    for rot, axis in ((d._Rz, 2), (d._Rx, 0)):
        test_the_rotations_are_proper_and_turn_about_their_axis(rot, axis)
    test_the_points_are_where_the_geometry_puts_them()
    test_the_energies_are_those_of_the_two_masses_and_the_roll_inertia()
    d.equations_of_motion.cache_clear()
    d.split.cache_clear()
    M, C, G, B = d.split()
    # the parameters as arguments: lambdify is 20x cheaper than subs on these trees
    f = sp.lambdify(ALL_ARGS, [M, C, G, B], "numpy")
    return lambda *a: f(*a, *VALUES)


@pytest.fixture
def jacobi():
    """The Jacobi integral as a numeric function (it does not need split). Made
    for each test (0.3 s): mutmut maps a function to the tests that ran it, and
    a module fixture runs only in the first test."""
    h = sp.lambdify(ALL_ARGS, d.jacobi_integral(), "numpy")
    return lambda *a: h(*a, *VALUES)


def _parts(f, *args):
    return [np.array(a, dtype=float) for a in f(*args)]


def _sample(rng):
    """(speed, steer, roll, trunk, roll rate, trunk rate, yaw)."""
    return (
        rng.uniform(0.5, 4.0),
        rng.uniform(-0.5, 0.5),
        rng.uniform(-0.6, 0.6),
        rng.uniform(-0.6, 0.6),
        rng.uniform(-1, 1),
        rng.uniform(-1, 1),
        rng.uniform(-np.pi, np.pi),
    )


@pytest.mark.parametrize("seed", range(3))
def test_the_lagrangian_gives_the_closed_forms_of_eq_3(derived, seed):
    f = derived
    speed, steer, roll, trunk, rb, rh, yaw = _sample(np.random.default_rng(seed))
    w = float(eq.yaw_rate(P, speed, steer, roll))
    M, C, G, B = _parts(f, roll, trunk, rb, rh, speed, w, steer, yaw)
    scale = P.m_b * P.g * P.h_b
    np.testing.assert_allclose(M, req.mass_matrix(P, roll, trunk, 0.0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(B, req.input_matrix(P, roll, trunk), rtol=0, atol=1e-12 * scale)
    D = req.drift(P, speed, steer, roll, trunk, rb, rh, 0.0)
    np.testing.assert_allclose(-(C + G).ravel(), D, rtol=0, atol=1e-12 * scale)
    # G is the part free of every rate: C vanishes with the rates and the speed
    _, C0, G0, _ = _parts(f, roll, trunk, 0.0, 0.0, 0.0, 0.0, steer, yaw)
    np.testing.assert_allclose(C0, 0.0, atol=1e-12 * scale)
    np.testing.assert_allclose(G0, G, rtol=1e-12)
    # and the yaw drops out
    np.testing.assert_allclose(_parts(f, roll, trunk, rb, rh, speed, w, steer, yaw + 1.0)[2], G, rtol=1e-12)


def test_the_jacobi_integral_at_standstill_is_the_energy(jacobi):
    h = jacobi
    rng = np.random.default_rng(11)
    for _ in range(3):
        _, steer, roll, trunk, rb, rh, yaw = _sample(rng)
        x = np.zeros(11)
        x[5], x[6], x[7], x[9], x[10] = steer, roll, rb, trunk, rh
        assert h(roll, trunk, rb, rh, 0.0, 0.0, steer, yaw) == pytest.approx(req.energy(P, x), rel=1e-12)


def test_the_jacobi_integral_is_conserved_in_a_steady_turn(derived, jacobi):
    # constant v, psi' and steering, no torque (u = 0): the Lagrangian is time-invariant,
    # so h = q' dL/dq' - L is constant along q'' = -M^-1 (C + G)
    f, h = derived, jacobi
    rng = np.random.default_rng(7)
    for _ in range(3):
        speed, steer, roll, trunk, rb, rh, yaw = _sample(rng)
        w = rng.uniform(-0.8, 0.8)
        M, C, G, _ = _parts(f, roll, trunk, rb, rh, speed, w, steer, yaw)
        qdd = np.linalg.solve(M, -(C + G).ravel())
        x, xd = np.array([roll, trunk, rb, rh]), np.array([rb, rh, *qdd])
        dt = 1e-5
        rate = (h(*(x + dt * xd), speed, w, steer, yaw) - h(*(x - dt * xd), speed, w, steer, yaw)) / (2 * dt)
        power = np.abs(xd[:2] @ (C + G).ravel()) + np.abs(xd[2:] @ M @ xd[:2])  # of each part
        assert abs(rate) < 1e-7 * power, (rate, power)
        # at speed it is not the energy of the roll motion alone
        assert abs(h(*x, speed, w, steer, yaw) - h(*x, 0.0, 0.0, steer, yaw)) > 1e-3
