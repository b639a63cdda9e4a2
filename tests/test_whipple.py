"""The Whipple-Carvallo bicycle with gyrobalancer (issue 17).

Published values: Meijaard, Papadopoulos, Ruina and Schwab, "Linearized
dynamics equations for the balance and steer of a bicycle: a benchmark and
review", Proc. R. Soc. A 463:1955-1982 (2007), doi:10.1098/rspa.2007.1857:
the benchmark's coefficient matrices M, C1, K0, K2 (Sec. 6, printed to 14
decimals), the eigenvalues at v = 0..10 m/s (Table 2) and the weave and
capsize speeds. Transcribed as quoted in sympy's bicycle example
(doc/src/modules/physics/mechanics/examples/bicycle_example.rst, "Table 2
on pg. 1971", v = 0..5) and in D. L. Peterson's whippleeig.cpp
(``meijaard_evals``, v = 0..10); the two agree.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.primitives import FirstOrderTaylorApproximation

from bikebot_drake.analysis import whipple_eigs as we
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.whipple import (
    STATE_NAMES,
    WhippleModel,
    WhippleParams,
    WhipplePlant,
    WhipplePlant_,
    benchmark,
    bikebot,
    pitch_for,
)

PUBLISHED_MATRICES = {
    "M": [[80.81722, 2.31941332208709], [2.31941332208709, 0.29784188199686]],
    "C1": [[0.0, 33.86641391492494], [-0.85035641456978, 1.68540397397560]],
    "K0": [[-80.95, -2.59951685249872], [-2.59951685249872, -0.80329488458618]],
    "K2": [[0.0, 76.59734589573222], [0.0, 2.65431523794604]],
}
#: Table 2: v (m/s) -> (weave re, weave im) or None where weave is two real roots.
WEAVE = {
    1: (3.52696170990070, 0.80774027519930),
    2: (2.68234517512745, 1.68066296590675),
    3: (1.70675605663975, 2.31582447384325),
    4: (0.41325331521125, 3.07910818603206),
    5: (-0.77534188219585, 4.46486771378823),
    6: (-1.52644486584142, 5.87673060598709),
    7: (-2.13875644258362, 7.19525913329805),
    8: (-2.69348683581097, 8.46037971396931),
    9: (-3.21675402252485, 9.69377351531791),
    10: (-3.72016840437287, 10.90681139476287),
}
#: Table 2: v -> (capsize, castering), real.
REAL = {
    0: (-3.13164324790656, -5.53094371765393),
    1: (-3.13423125066578, -7.11008014637442),
    2: (-3.07158645641514, -8.67387984831735),
    3: (-2.63366137253667, -10.35101467245920),
    4: (-1.42944427361326, -12.15861426576447),
    5: (-0.32286642900409, -14.07838969279822),
    6: (-0.00406690076970, -16.08537123098030),
    7: (0.10268170574766, -18.15788466125260),
    8: (0.14327879765713, -20.27940894394570),
    9: (0.15790184030917, -22.43788559040860),
    10: (0.16105338653172, -24.62459635017400),
}
WEAVE_SPEED, CAPSIZE_SPEED = 4.29238253634111, 6.02426201538837
#: Printed to 14 decimals; the 100k-operation equations in double precision
#: reproduce them to ~2e-14, so the tolerance is a few units of the last digit.
TOL = 5e-14


@pytest.fixture(scope="module")
def model():
    return WhippleModel(benchmark())


def test_benchmark_matrices_match_published(model):
    bm = we.benchmark_matrices(model)
    for name, want in PUBLISHED_MATRICES.items():
        np.testing.assert_allclose(getattr(bm, name), want, rtol=0, atol=TOL * 10, err_msg=name)


@pytest.mark.parametrize("v", range(11))
def test_eigenvalues_match_table_2(model, v):
    e = we.lean_steer_eigenvalues(model, [v])[0]
    if v == 0:
        # Standing still: two inverted-pendulum pairs +-3.1316, +-5.5309.
        want = sorted([*REAL[0], -REAL[0][0], -REAL[0][1]])
        np.testing.assert_allclose(e.real, want, atol=TOL * 10)
        assert np.all(e.imag == 0)
        return
    real = np.sort(e[np.abs(e.imag) < 1e-9].real)
    cplx = e[e.imag > 1e-9]
    np.testing.assert_allclose(real, sorted(REAL[v]), atol=TOL * 10)
    assert len(cplx) == 1
    np.testing.assert_allclose([cplx[0].real, cplx[0].imag], WEAVE[v], atol=TOL * 10)


def test_weave_and_capsize_speeds(model):
    weave, capsize = we.stable_band(model)
    assert weave == pytest.approx(WEAVE_SPEED, abs=TOL)
    assert capsize == pytest.approx(CAPSIZE_SPEED, abs=TOL)


def test_jacobian_matches_drake_taylor_approximation(model):
    """The AutoDiff Jacobian of the model is Drake's first-order Taylor
    approximation of WhipplePlant (not an equilibrium: x moves at v)."""
    plant = WhipplePlant(benchmark())
    ctx = plant.CreateDefaultContext()
    ctx.SetContinuousState(model.upright_state(5.0))
    plant.get_input_port(0).FixValue(ctx, np.zeros(3))
    lin = FirstOrderTaylorApproximation(plant, ctx)
    idx = [STATE_NAMES.index(n) for n in we.LEAN_STEER]
    np.testing.assert_allclose(lin.A()[np.ix_(idx, idx)], we.lean_steer_A(model, 5.0), atol=1e-12)


def test_plant_system_properties():
    plant = WhipplePlant()
    assert not plant.HasAnyDirectFeedthrough()
    ad = plant.ToAutoDiffXd()
    sym = plant.ToSymbolic()
    assert isinstance(WhipplePlant_[AutoDiffXd], type) and ad is not None
    ctx = sym.CreateDefaultContext()
    sym.get_input_port(0).FixValue(ctx, np.array([Expression(0), Expression(0), Expression(0)]))
    deriv = sym.EvalTimeDerivatives(ctx).CopyToVector()
    assert deriv.shape == (len(STATE_NAMES),)


def test_batched_matches_scalar(model):
    rng = np.random.default_rng(1)
    X = np.array([model.upright_state(3.0)] * 5).T + 0.05 * rng.standard_normal((len(STATE_NAMES), 5))
    U = 0.5 * rng.standard_normal((3, 5))
    batch = model.dynamics(X, {"actuation": U})
    for j in range(5):
        np.testing.assert_allclose(batch[:, j], model.dynamics(X[:, j], {"actuation": U[:, j]}), rtol=1e-12)


def test_pitch_solves_contact_and_speed_is_kinematic(model):
    x = model.upright_state(4.0, roll=0.3, steer=0.4)
    assert abs(model.derived(x)[4]) < 1e-12  # front_contact_height
    assert abs(pitch_for(benchmark(), 0.0, 0.0)) < 1e-14
    xdot = model.dynamics(x, {"actuation": np.zeros(3)})
    speed = model.derived(x)[0]
    assert xdot[0] == pytest.approx(speed * np.cos(x[2]))
    # The contact constraint's drift: d/dt height = 0 along the motion.
    h = 1e-6
    assert abs(model.derived(x + h * xdot)[4]) < 1e-10


def test_flywheel_roll_torque_sign():
    """Pivoting at u_w gives the roll torque -I_z omega_s u_w (Eq. 11, the
    riderless plant's sign): at rest upright the initial roll acceleration
    from the pivot rate alone is -I_z omega_s u_w / M_rr (with the steer
    held by a torque-free fork the lean-steer coupling adds to it, so the
    check is on the lean row's right-hand side)."""
    wp = benchmark().replace(I_z=0.036, omega_s=157.08)
    m = WhippleModel(wp)
    x = m.upright_state(0.0)
    q, u = m._speeds(x)
    from bikebot_drake.plant.whipple import reduced_mass_forcing

    _, r0 = reduced_mass_forcing(m.k, q, u, {"rear_torque": 0.0, "steer_torque": 0.0, "pivot_rate": 0.0})
    _, r1 = reduced_mass_forcing(m.k, q, u, {"rear_torque": 0.0, "steer_torque": 0.0, "pivot_rate": 2.0})
    assert r1[0] - r0[0] == pytest.approx(-0.036 * 157.08 * 2.0, rel=1e-9)
    p = BikebotParams()
    assert eq.gyro_torque(p, 0.0, 0.0, 0.0, 0.0, 2.0) == pytest.approx(-p.I_z * p.omega_s * 2.0)


def test_bikebot_mapping_keeps_table_1_totals():
    p = BikebotParams()
    wp = bikebot(p)
    masses = [wp.mR, wp.mF, wp.mH, wp.mB]
    xs = [0.0, wp.w, wp.xH, wp.xB]
    zs = [-wp.rR, -wp.rF, wp.zH, wp.zB]
    assert sum(masses) == pytest.approx(p.m_b)
    assert np.dot(masses, xs) / p.m_b == pytest.approx(p.l_b)
    assert np.dot(masses, zs) / p.m_b == pytest.approx(-p.h_b)
    own = wp.IRxx + wp.IFxx + wp.IHxx + wp.IBxx
    roll_inertia = own + sum(m * (z + p.h_b) ** 2 for m, z in zip(masses, zs, strict=True))
    assert roll_inertia == pytest.approx(p.J_b)
    assert (wp.w, wp.c, wp.lam, wp.I_z, wp.omega_s) == (p.l, p.l_t, p.eps, p.I_z, p.omega_s)
    with pytest.raises(ValueError, match="J_b"):
        bikebot(p.replace(J_b=0.5))
    with pytest.raises(ValueError, match="rR must be > 0"):
        WhippleParams(rR=0.0)


@pytest.mark.parametrize("v", [0.5, 2.0, 4.0])
def test_kinematic_limit_lean_row(v):
    """The Whipple bicycle with massless fork and wheels, no flywheel and the
    steer prescribed, against the riderless plant's Eq. (12) lean row.

    Agree exactly: the roll inertia J_b + m h^2, gravity -m g h, and the
    centrifugal steer stiffness m h v^2 cos(eps) / l. Differ, all through
    the trail c, which Eq. (1) leaves out of the yaw rate: the benchmark's
    yaw rate is (v delta + c delta') cos(lam) / w, so the Whipple lean row
    has a steer-acceleration term m h l_b c cos(lam) / w (0.45 kg m^2 for
    the bikebot; 0 in Eq. 12) and a larger steer-rate term, by m h c
    cos(lam) v / w (1.67 v N m s; +22%); and the front contact moves
    sideways by c cos(lam) per radian of steer (the trail normal to the
    steer axis' ground projection), so the trail's gravity term is Eq. (12)'s
    m g l_t l_b / l times cos(lam) (-6.92 against -7.36 N m/rad, 6%).
    """
    p = BikebotParams(I_z=0.0)
    kin = we.kinematic_lean_row(p, v)
    whip = we.whipple_lean_row(we.kinematic_limit_params(p), v)
    m, h, c, lb, w, cl = p.m_b, p.h_b, p.l_t, p.l_b, p.l, np.cos(p.eps)
    assert whip["M_rr"] == pytest.approx(kin["M_rr"], rel=1e-12)
    assert whip["K_rr"] == pytest.approx(kin["K_rr"], rel=1e-12)
    assert abs(whip["C_rr"]) < 1e-12 and kin["C_rr"] == 0
    assert kin["M_rs"] == 0
    assert whip["M_rs"] == pytest.approx(m * h * lb * c * cl / w, rel=1e-9)
    assert whip["C_rs"] - kin["C_rs"] == pytest.approx(m * h * c * cl * v / w, rel=1e-9)
    gravity_kin = -m * p.g * c * lb / w
    assert whip["K_rs"] - kin["K_rs"] == pytest.approx(-gravity_kin * (1 - cl), rel=1e-9)


def test_eigen_sweep_json():
    s = we.eigen_sweep(params=benchmark(), speeds=np.arange(0, 10.01, 1.0))
    d = s.to_json()
    assert len(d["speeds_mps"]) == 11 and len(d["eigenvalues"][0]) == 4
    assert d["weave_speed_mps"] == pytest.approx(WEAVE_SPEED, abs=1e-12)
    assert d["capsize_speed_mps"] == pytest.approx(CAPSIZE_SPEED, abs=1e-12)


@pytest.mark.slow
@pytest.mark.xdist_group("whipple_derive")  # with test_mutants_whipple_generated.py: one derive()
def test_generated_module_is_up_to_date():
    """Regenerate the equations (sympy, ~35 s) and compare with the file."""
    pytest.importorskip("sympy")
    from bikebot_drake.plant import whipple_derivation

    assert whipple_derivation.generate() == whipple_derivation.GENERATED.read_text()


def test_cli_eigs_whipple_json(tmp_path):
    import json

    from bikebot_drake.cli import main

    out = tmp_path / "eigs.json"
    argv = ["eigs", "--model", "whipple", "--bicycle", "benchmark", "--speeds", "0:10:1"]
    assert main([*argv, "--json", str(out), "--out", str(tmp_path)]) == 0
    d = json.loads(out.read_text())
    assert d["speeds_mps"] == [float(v) for v in range(11)]
    assert d["eigenvalues"][5][0] == pytest.approx([REAL[5][1], 0.0], abs=1e-12)
    assert d["weave_speed_mps"] == pytest.approx(WEAVE_SPEED, abs=1e-12)
    assert d["capsize_speed_mps"] == pytest.approx(CAPSIZE_SPEED, abs=1e-12)
    assert (tmp_path / "whipple_eigs.png").exists()
