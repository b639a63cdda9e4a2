"""The gyro's standstill certificate (analysis/sos_gyro.py): its SOS
pieces against answers known by hand, and the certified set against
trajectories of the loop integrated here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bikebot_drake.analysis import sos, sos_gyro
from bikebot_drake.analysis.roa import RoaConfig


def _quadratic_V():
    mons = sos_gyro._even_monomials(2)
    coef = np.array([1.0 if sum(m) == 2 and max(m) == 2 else 0.0 for m in mons])
    return coef, mons


def test_face_minimum_of_the_unit_sphere_function_is_one():
    coef, mons = _quadratic_V()  # V = |w|^2: its least value on the faces of the unit box is 1
    assert sos_gyro.face_minimum(coef, mons) == pytest.approx(1.0, abs=1e-6)


def test_annulus_margin_of_a_linear_field_matches_the_hand_value():
    """T = -w, V = |w|^2: dV/dt = -2V, so on {1/4 <= V <= 1} the least decay
    is 1/2; a remainder bound lowers it."""
    coef, mons = _quadratic_V()
    exps = sos._exponents(3, 3)
    T = np.zeros((3, len(exps)))
    for i in range(3):
        T[i, exps.index(tuple(int(k == i) for k in range(3)))] = -1.0
    eps0 = sos_gyro.annulus_certificate((exps, T), np.zeros(3), coef, mons, level=1.0, inner=0.25)
    assert eps0 == pytest.approx(0.5, abs=1e-5)
    eps1 = sos_gyro.annulus_certificate((exps, T), np.full(3, 0.05), coef, mons, level=1.0, inner=0.25)
    assert 0 < eps1 < eps0 - 1e-3


def test_box_coordinates_are_the_fields_own():
    """The box field on floats is the standstill field moved linearly: at
    random states its rate, mapped back, equals gyro_standstill_field's."""
    cfg = RoaConfig(speed=0.0, controller="gyro")
    f, scale = sos.gyro_standstill_field(cfg)
    g = sos_gyro.gyro_box_field(cfg, roll_halfwidth=math.radians(0.1), pivot_error_max=0.01)
    W = np.random.default_rng(0).uniform(-1, 1, (3, 50))
    X = g.to_state(W)
    assert np.allclose(g.to_w(X), W)
    dX = g.to_state(np.array(g(list(W))))
    ref = scale[:, None] * np.array(f(list(X / scale[:, None])))
    assert np.allclose(dX, ref, rtol=1e-10, atol=1e-14)


def test_the_point_field_and_the_traced_box_field_are_the_generic_ones():
    """gyro_standstill_field at one point of AutoDiffXd (its branch for
    scalars that are not floats, which the traced values take) equals its
    float batch column by column, and the box field traced from it (run as generated
    Python, no numba) equals gyro_box_field, at random states of the box and
    beyond it (where the law's pivot-rate bounds act)."""
    from bikebot_drake import _compile

    cfg = RoaConfig(speed=0.0, controller="gyro")
    from pydrake.autodiffutils import AutoDiffXd

    f, _ = sos.gyro_standstill_field(cfg)
    Z = np.random.default_rng(1).uniform(-30, 30, (3, 40))
    batch = np.array(f(list(Z)))
    points = np.array([[d.value() for d in f([AutoDiffXd(v) for v in Z[:, j]])] for j in range(Z.shape[1])]).T
    np.testing.assert_allclose(points, batch, rtol=1e-12, atol=1e-12)
    box = dict(roll_halfwidth=math.radians(0.1), pivot_error_max=0.01)
    g = sos_gyro.gyro_box_field(cfg, **box)
    source = sos_gyro.gyro_box_field_source(cfg, name="box_field", **box)
    traced = _compile.CompiledFunction("box_field", source, 3, use_numba=False)
    W = np.random.default_rng(2).uniform(-3, 3, (3, 40))
    at_W = np.array([traced(W[:, j]) for j in range(W.shape[1])]).T
    np.testing.assert_allclose(at_W, np.array(g(list(W))), rtol=1e-12, atol=1e-12)


@pytest.mark.slow
def test_gyro_certificate_set_is_invariant_on_sampled_trajectories():
    """The certificate (one annulus level, 200 validation states) holds, its
    states recover on the 100 Hz loop, and 300 states sampled in its set,
    integrated here on the continuous loop (RK4 of the float field, 20 s:
    _rk4_path), never leave it and end with V at most max(V(0), the inner
    level)."""
    cfg = RoaConfig(speed=0.0, controller="gyro")
    cert = sos_gyro.gyro_certificate(cfg, inner_fractions=(0.1,), samples=200)
    assert cert["certified"] and cert["eps"] > 0
    # all recover on the true 100 Hz loop (with its pivot servo, which the certified field has not:
    # a few states near the set's boundary end just outside it there, docs/roa.md)
    assert cert["validation_samples"] == 200 and cert["validation_not_recovered"] == 0
    coef, mons = np.array(cert["V_coefficients"]), [tuple(m) for m in cert["V_monomials"]]
    b = cert["box"]
    box = dict(roll_halfwidth=math.radians(b["roll_halfwidth_deg"]), pivot_error_max=b["pivot_error_max_rad"])
    g = sos_gyro.gyro_box_field(cfg, **box)
    W = sos_gyro.sample_set(coef, mons, cert["level"], 300, np.random.default_rng(5))
    path = _rk4_path(cfg, g, box, W, h=0.01, steps=2000)  # (2001, 3, 300): W, then after each step
    assert np.all(np.abs(path[1:]) <= 1.0)
    V = sos_gyro.V_values(coef, mons, path.transpose(1, 0, 2).reshape(3, -1)).reshape(path.shape[0], -1)
    assert np.all(V.max(axis=0) <= cert["level"] * (1 + 1e-9))
    assert np.all(V[-1] <= np.maximum(V[0], cert["inner"]) * (1 + 1e-9))


#: The RK4 of the invariance test, for numba: the same operations in the same
#: order as the generic loop of _rk4_path, on one state at a time, calling
#: the box field traced from its source (sos_gyro.gyro_box_field_source).
_RK4_SOURCE = """
def rk4_path(W0, h, steps, path):
    w = np.empty(3)
    for j in range(W0.shape[1]):
        x0, x1, x2 = W0[0, j], W0[1, j], W0[2, j]
        path[0, 0, j], path[0, 1, j], path[0, 2, j] = x0, x1, x2
        for s in range(steps):
            w[0], w[1], w[2] = x0, x1, x2
            a0, a1, a2 = box_field(w)
            w[0], w[1], w[2] = x0 + h / 2 * a0, x1 + h / 2 * a1, x2 + h / 2 * a2
            b0, b1, b2 = box_field(w)
            w[0], w[1], w[2] = x0 + h / 2 * b0, x1 + h / 2 * b1, x2 + h / 2 * b2
            c0, c1, c2 = box_field(w)
            w[0], w[1], w[2] = x0 + h * c0, x1 + h * c1, x2 + h * c2
            d0, d1, d2 = box_field(w)
            x0 = x0 + h / 6 * (a0 + 2 * b0 + 2 * c0 + d0)
            x1 = x1 + h / 6 * (a1 + 2 * b1 + 2 * c1 + d1)
            x2 = x2 + h / 6 * (a2 + 2 * b2 + 2 * c2 + d2)
            path[s + 1, 0, j], path[s + 1, 1, j], path[s + 1, 2, j] = x0, x1, x2
"""


def _rk4_path(cfg, g, box, W, *, h, steps):
    """RK4 of the box field g from the columns of W: the states (steps + 1,
    3, m). With numba, one compiled loop over the field traced from the same
    source (its values checked against g's at W first); else the loop on
    numpy batches of g (8000 batch calls, about 4.5 s CPU against 0.5 s)."""
    from bikebot_drake import _compile

    if _compile.backend() == "numba":
        field = sos_gyro.gyro_box_field_source(cfg, name="box_field", **box)
        head = "import math\n\nimport numpy as np\n\n\n"
        module = _compile.compile_module(
            "test_gyro_rk4", head + field + "\n\n" + _RK4_SOURCE, ["box_field", "rk4_path"]
        )
        at_W = np.array([module.box_field(np.ascontiguousarray(W[:, j])) for j in range(W.shape[1])]).T
        np.testing.assert_allclose(at_W, np.array(g(list(W))), rtol=1e-12, atol=1e-15)
        path = np.empty((steps + 1, *W.shape))
        module.rk4_path(np.ascontiguousarray(W, float), h, steps, path)
        return path
    F = lambda W: np.array(g(list(W)))  # noqa: E731
    path = [W]
    for _ in range(steps):
        k1 = F(W)
        k2 = F(W + h / 2 * k1)
        k3 = F(W + h / 2 * k2)
        k4 = F(W + h * k3)
        W = W + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        path.append(W)
    return np.array(path)
