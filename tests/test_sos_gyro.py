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


@pytest.mark.slow
def test_gyro_certificate_set_is_invariant_on_sampled_trajectories():
    """The certificate (one annulus level, 200 validation states) holds, its
    states recover on the 100 Hz loop, and 300 states sampled in its set,
    integrated here on the continuous loop (RK4 of the float field, 20 s),
    never leave it and end with V at most max(V(0), the inner level)."""
    cfg = RoaConfig(speed=0.0, controller="gyro")
    cert = sos_gyro.gyro_certificate(cfg, inner_fractions=(0.1,), samples=200)
    assert cert["certified"] and cert["eps"] > 0
    # all recover on the true 100 Hz loop (with its pivot servo, which the certified field has not:
    # a few states near the set's boundary end just outside it there, docs/roa.md)
    assert cert["validation_samples"] == 200 and cert["validation_not_recovered"] == 0
    coef, mons = np.array(cert["V_coefficients"]), [tuple(m) for m in cert["V_monomials"]]
    box = cert["box"]
    g = sos_gyro.gyro_box_field(
        cfg,
        roll_halfwidth=math.radians(box["roll_halfwidth_deg"]),
        pivot_error_max=box["pivot_error_max_rad"],
    )
    W = sos_gyro.sample_set(coef, mons, cert["level"], 300, np.random.default_rng(5))
    F = lambda W: np.array(g(list(W)))  # noqa: E731
    h = 0.01
    V0 = sos_gyro.V_values(coef, mons, W)
    vmax = V0.copy()
    for _ in range(2000):
        k1 = F(W)
        k2 = F(W + h / 2 * k1)
        k3 = F(W + h / 2 * k2)
        k4 = F(W + h * k3)
        W = W + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        assert np.all(np.abs(W) <= 1.0)
        vmax = np.maximum(vmax, sos_gyro.V_values(coef, mons, W))
    assert np.all(vmax <= cert["level"] * (1 + 1e-9))
    assert np.all(sos_gyro.V_values(coef, mons, W) <= np.maximum(V0, cert["inner"]) * (1 + 1e-9))
