"""Roll dynamics of Eq. (12) against an independent Lagrangian derivation.

The bike is a rigid body of mass m_b, roll inertia J_b about the x axis
through G, with G at [l_b, 0, -h_b] in frame B (origin at the rear contact
C2; B is N rotated by yaw psi about Z-down, then by roll phi_b about x). The
planar motion of C2 (speed v(t), yaw psi(t)) is prescribed, so roll is the
one generalised coordinate. The ground's contact forces act on the x axis of
B at ground level and do no work in roll. The flywheel is a thin disc (spin
inertia I_z, transverse I_z / 2) at G, pivoting by phi_w about the body's y
axis, spinning at omega_s relative to its gimbal.
"""

import numpy as np
import pytest
import sympy as sp

from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq

t = sp.symbols("t")
m, J, h, lb, g, Iz, ws = sp.symbols("m_b J_b h_b l_b g I_z omega_s", positive=True)
phi = sp.Function("phi_b")(t)
psi = sp.Function("psi")(t)
phiw = sp.Function("phi_w")(t)
X = sp.Function("X")(t)
Y = sp.Function("Y")(t)


def Rz(a):
    return sp.Matrix([[sp.cos(a), -sp.sin(a), 0], [sp.sin(a), sp.cos(a), 0], [0, 0, 1]])


def Rx(a):
    return sp.Matrix([[1, 0, 0], [0, sp.cos(a), -sp.sin(a)], [0, sp.sin(a), sp.cos(a)]])


def Ry(a):
    return sp.Matrix([[sp.cos(a), 0, sp.sin(a)], [0, 1, 0], [-sp.sin(a), 0, sp.cos(a)]])


def _roll_equation(lagrangian):
    """Generalised force on roll: d/dt dL/dphi' - dL/dphi, with the planar
    kinematics X' = v cos psi, Y' = v sin psi substituted afterwards."""
    dphi = sp.diff(phi, t)
    return sp.diff(sp.diff(lagrangian, dphi), t) - sp.diff(lagrangian, phi)


def _rigid_bike_lagrangian():
    R = Rz(psi) * Rx(phi)
    rG = sp.Matrix([X, Y, 0]) + R * sp.Matrix([lb, 0, -h])
    vG = sp.diff(rG, t)
    T = sp.Rational(1, 2) * m * (vG.T * vG)[0] + sp.Rational(1, 2) * J * sp.diff(phi, t) ** 2
    V = -m * g * rG[2]  # Z is down
    return T - V


def _flywheel_kinetic_energy():
    # Body angular velocity in B: roll rate about x plus yaw rate about Z_N.
    w_body = sp.Matrix([sp.diff(phi, t), 0, 0]) + Rx(phi).T * sp.Matrix([0, 0, sp.diff(psi, t)])
    w_gimbal = Ry(phiw).T * (w_body + sp.Matrix([0, sp.diff(phiw, t), 0]))
    w_disc = w_gimbal + sp.Matrix([0, 0, ws])
    inertia = sp.diag(Iz / 2, Iz / 2, Iz)
    return sp.Rational(1, 2) * (w_disc.T * inertia * w_disc)[0]


def _numeric(expr, values):
    """Substitute derivatives (highest first) and symbols by numbers."""
    v, a, w, dw, r, dr, ddr, pw, dpw = (
        values[k] for k in ("v", "a", "w", "dw", "roll", "droll", "ddroll", "pivot", "dpivot")
    )
    y = values["yaw"]
    subs = [
        (sp.diff(X, t, 2), a * np.cos(y) - v * w * np.sin(y)),
        (sp.diff(Y, t, 2), a * np.sin(y) + v * w * np.cos(y)),
        (sp.diff(X, t), v * np.cos(y)),
        (sp.diff(Y, t), v * np.sin(y)),
        (sp.diff(psi, t, 2), dw),
        (sp.diff(psi, t), w),
        (sp.diff(phi, t, 2), ddr),
        (sp.diff(phi, t), dr),
        (sp.diff(phiw, t), dpw),
        (psi, y),
        (phi, r),
        (phiw, pw),
    ]
    out = expr
    for old, new in subs:
        out = out.subs(old, new)
    return float(out.subs(values["symbols"]))


def _symbols(p):
    return {m: p.m_b, J: p.J_b, h: p.h_b, lb: p.l_b, g: p.g, Iz: p.I_z, ws: p.omega_s}


RNG = np.random.default_rng(3)


@pytest.fixture(scope="module")
def rigid_roll_equation():
    return sp.expand(_roll_equation(_rigid_bike_lagrangian()))


@pytest.mark.parametrize("sample", range(6))
def test_rigid_bike_roll_equation_matches_eq_12_without_gyro_or_trail(rigid_roll_equation, sample):
    # I_z = 0 and l_t = 0: Eq. (12) must be exactly the Lagrangian roll equation.
    p = BikebotParams(I_z=0.0, l_t=0.0)
    speed, accel = RNG.uniform(0.5, 3.0), RNG.uniform(-1, 1)
    steer, steer_rate, roll, roll_rate, yaw = RNG.uniform(-0.4, 0.4, 5)
    w = eq.yaw_rate(p, speed, steer, roll)
    dw = eq.yaw_accel(p, speed, accel, steer, steer_rate, roll, roll_rate)
    ddr = eq.roll_accel(p, speed, accel, steer, steer_rate, roll, roll_rate, 0.0, 0.0)
    values = dict(
        v=speed,
        a=accel,
        w=w,
        dw=dw,
        roll=roll,
        droll=roll_rate,
        ddroll=ddr,
        pivot=0.0,
        dpivot=0.0,
        yaw=yaw,
        symbols=_symbols(p),
    )
    # The model's roll acceleration must zero the Lagrangian residual.
    residual = _numeric(rigid_roll_equation, values)
    scale = p.m_b * p.g * p.h_b
    assert abs(residual) < 1e-10 * scale


def test_trail_term_is_the_gravity_torque_about_the_shifted_support_line():
    # Steering by phi with trail l_t moves the front contact by l_t tan(phi) to the
    # left, so at G (l_b ahead of C2) the support line lies d = l_t tan(phi) l_b / l
    # to the left of the frame. Potential of G rolling about that line:
    # V = m g (h_b cos(phi_b) - d sin(phi_b)); the torque is -dV/dphi_b.
    p = BikebotParams()
    r, s, d = sp.symbols("r s d")
    V = m * g * (h * sp.cos(r) - d * sp.sin(r))
    torque = -sp.diff(V, r)
    for steer, roll in RNG.uniform(-0.4, 0.4, (5, 2)):
        dd = p.l_t * np.tan(steer) * p.l_b / p.l
        expected = float(torque.subs({r: roll, d: dd, **_symbols(p)}))
        model = eq.trail_torque(p, steer, roll) + eq.gravity_torque(p, roll)
        assert model == pytest.approx(expected, rel=1e-12)


@pytest.fixture(scope="module")
def flywheel_roll_equation():
    T = _flywheel_kinetic_energy()
    return sp.expand(_roll_equation(T)), sp.expand(sp.diff(T, sp.diff(phi, t), 2))


@pytest.mark.parametrize("sample", range(5))
def test_flywheel_roll_inertia_and_gyroscopic_terms_match_the_convention(flywheel_roll_equation, sample):
    # READING-NOTES convention: J_t's flywheel part is 0.5 I_z (1 + sin^2 phi_w) and the
    # torque linear in omega_s is -I_z omega_s cos(phi_w) (phi_w' + psi' sin(phi_b)).
    roll_eq, inertia = flywheel_roll_equation
    p = BikebotParams()
    roll, roll_rate, pivot, pivot_rate, w = RNG.uniform(-0.6, 0.6, 5)
    values = dict(
        v=0.0,
        a=0.0,
        w=w,
        dw=0.0,
        roll=roll,
        droll=roll_rate,
        ddroll=0.0,
        pivot=pivot,
        dpivot=pivot_rate,
        yaw=0.0,
        symbols=_symbols(p),
    )
    lag_inertia = _numeric(inertia, values)
    model_inertia = eq.roll_inertia(p, pivot) - eq.roll_inertia(p.replace(I_z=0.0), pivot)
    assert lag_inertia == pytest.approx(model_inertia, rel=1e-12)
    # The part of the Lagrangian's generalised force that is linear in omega_s:
    lin = sp.diff(roll_eq, ws)
    lag_gyro = -_numeric(lin, values) * p.omega_s  # moved to the right-hand side as a torque
    # The model's torque is affine in omega_s: its omega_s-slope times omega_s.
    p0 = p.replace(omega_s=0.0)

    def model_torque(q):
        return eq.gyro_gain(q, roll, roll_rate, w, pivot) * (pivot_rate + w * np.sin(roll))

    model_gyro = model_torque(p) - model_torque(p0)
    assert model_gyro == pytest.approx(lag_gyro, rel=1e-10)
    assert model_gyro == pytest.approx(
        -p.I_z * p.omega_s * np.cos(pivot) * (pivot_rate + w * np.sin(roll)), rel=1e-12
    )


@pytest.fixture(scope="module")
def full_roll_equation():
    # Rigid bike + flywheel + the trail's potential (the support line shifted by d at G).
    d = sp.symbols("d")
    L = _rigid_bike_lagrangian() + _flywheel_kinetic_energy() + m * g * d * sp.sin(phi)
    return sp.expand(_roll_equation(L)), d


@pytest.mark.parametrize("sample", range(6))
def test_full_model_at_speed_matches_the_lagrangian_up_to_the_papers_small_gyro_terms(
    full_roll_equation, sample
):
    # Everything on at once: speed, Table 1 flywheel, trail, pivot angle and rate.
    # The paper's g_w keeps only part of the terms of order I_z x (body rate)^2; the
    # exact Lagrangian differs from Eq. (12) by those, about 0.01 N m here. The
    # yaw-rate gyro term g_w psi' sin(phi_b) that the convention fixes is about 1 N m
    # at these states, so a wrong sign or the printed cos(phi_b) form fails.
    roll_eq, dsym = full_roll_equation
    p = BikebotParams()
    rng = np.random.default_rng(100 + sample)
    speed, accel = rng.uniform(1.5, 3.0), rng.uniform(-1, 1)
    steer, steer_rate, yaw = rng.uniform(-0.35, 0.35, 3)
    roll = rng.choice([-1, 1]) * rng.uniform(0.2, 0.5)
    roll_rate, pivot, pivot_rate = rng.uniform(-0.5, 0.5, 3)
    w = eq.yaw_rate(p, speed, steer, roll)
    dw = eq.yaw_accel(p, speed, accel, steer, steer_rate, roll, roll_rate)
    values = dict(
        v=speed,
        a=accel,
        w=w,
        dw=dw,
        roll=roll,
        droll=roll_rate,
        ddroll=0.0,
        pivot=pivot,
        dpivot=pivot_rate,
        yaw=yaw,
        symbols={**_symbols(p), dsym: p.l_t * np.tan(steer) * p.l_b / p.l},
    )
    r0 = _numeric(roll_eq, values)
    values["ddroll"] = 1.0
    inertia = _numeric(roll_eq, values) - r0
    lagrange_torque = -r0  # the torque that balances the roll equation at zero roll acceleration
    model_ddroll = eq.roll_accel(p, speed, accel, steer, steer_rate, roll, roll_rate, pivot, pivot_rate)
    J_t = eq.roll_inertia(p, pivot)
    assert inertia == pytest.approx(J_t, rel=1e-12)
    assert abs(model_ddroll * J_t - lagrange_torque) < 0.05
    gw = eq.gyro_gain(p, roll, roll_rate, w, pivot)
    assert abs(gw * w * np.sin(roll)) > 0.3  # the convention's term is large enough to be seen
