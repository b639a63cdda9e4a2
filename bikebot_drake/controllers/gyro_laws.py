"""The gyrobalancer laws (paper Secs. 3.2-3.3), written once.

Functions over numpy-style values (floats, batches, AutoDiffXd), for the
gyrobalancer controller, sweeps and analyses:

- :func:`pivot_rate_bounds`: f_wc^-(phi_w) <= u_w <= f_wc^+(phi_w) of
  Eq. (21), with the READING-NOTES form sqrt(2 gamma (phi_w^max - phi_w))
  near the stop (the largest rate that can still be braked in time).
- :func:`gyro_enhanced_tracking`: u_w^0 of Eq. (22), with g_w^-1 g_psi, and
  the corrected steering law of Eq. (23); d_0 and d-bar_0.
- :func:`orbital_energy`, :func:`orbital_law`, :func:`orbital_lyapunov`:
  the stationary orbital balance of Eqs. (28)-(31) with the readings of
  READING-NOTES (the factor b in E; gamma = g / (b I_z omega_s);
  xi_3 = sin(phi_w); u_g = cos(phi_w) u_w).
- :func:`orbit_requirements`, :func:`max_orbit_amplitude`,
  :func:`momentum_for_orbit`: what the orbit O_b of amplitude A asks of the
  pivot, and which orbits a flywheel can hold within Eq. (21).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bikebot_drake._math import clip_symmetric, stack, where
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import BikebotState

# ---------------------------------------------------------------------------
# Pivot limits: Eq. (21)
# ---------------------------------------------------------------------------


def pivot_rate_upper_bound(p: BikebotParams, pivot):
    """f_wc^+(phi_w) (rad/s): u_w^max up to phi_w1 = phi_w^max - (u_w^max)^2 /
    (2 gamma_w^max), then sqrt(2 gamma_w^max (phi_w^max - phi_w)), and 0 at or
    beyond the stop. Continuous at phi_w1."""
    room = p.phi_w_max - pivot
    braking = np.sqrt(2 * p.gamma_w_max * where(room > 0, room, 0 * room))
    return where(braking < p.u_w_max, braking, p.u_w_max + 0 * braking)


def pivot_rate_bounds(p: BikebotParams, pivot):
    """(f_wc^-(phi_w), f_wc^+(phi_w)) of Eq. (21), rad/s; f_wc^- = -f_wc^+(-phi_w)."""
    return -pivot_rate_upper_bound(p, -pivot), pivot_rate_upper_bound(p, pivot)


# ---------------------------------------------------------------------------
# Gyro-enhanced tracking: Eqs. (16)-(24)
# ---------------------------------------------------------------------------


def limit_pivot_rate(p: BikebotParams, pivot, u_w_cmd, u_w_prev, dt):
    """The pivot rate actually applied by a controller sampled every ``dt``
    s: the command clipped to f_wc^-(phi_w) <= u_w <= f_wc^+(phi_w) of
    Eq. (21), then changed by at most gamma_w^max dt from the previous sample.
    The acceleration limit has the last word: if the previous rate is above
    the bound (a sampled pivot braking along the continuous bound lags it
    slightly), the rate comes down at gamma_w^max rather than jumping; the
    plant's stop catches the rest. Floats or batches."""
    lo, hi = pivot_rate_bounds(p, pivot)
    u = np.minimum(np.maximum(u_w_cmd, lo), hi)
    step = p.gamma_w_max * dt
    return np.minimum(np.maximum(u, u_w_prev - step), u_w_prev + step)


def gyro_yaw_accel_equivalent(p: BikebotParams, state, pivot_rate):
    """g_w u_w / g_psi (rad/s^2): the yaw acceleration whose roll torque a
    pivot rate u_w replaces (Eq. 16), so u-bar_psi = u_psi - this keeps the
    balancing torque of Eq. (14) unchanged."""
    s = BikebotState(state)
    speed, steer, roll, roll_rate, pivot = s.speed, s.steer, s.roll, s.roll_rate, s.pivot
    w = eq.yaw_rate(p, speed, steer, roll)
    return eq.gyro_gain(p, roll, roll_rate, w, pivot) * pivot_rate / eq.yaw_accel_gain(p, roll)


def gyro_enhanced_tracking(p: BikebotParams, state, u_psi_int, u_psi_ext):
    """Controller C-bar's gyro and steering laws, Eqs. (22)-(23).

    With d_0 = u_psi^int - u_psi^ext (Eq. 19) and k = g_psi / g_w (so that a
    pivot rate u_w changes the needed yaw acceleration by -u_w / k):

        u_w^0 = sign(k d_0) min(|k| (|d_0| - eps_d), |f_wc^+-(phi_w)|)  if |d_0| > eps_d,
        u_w^0 = 0                                                        otherwise,
        u-bar_psi^int = u_psi^int - g_w u_w^0 / g_psi,
        d-bar_0 = d_0 - g_w u_w^0 / g_psi,

    using f_wc^+ for a positive u_w^0 and f_wc^- for a negative one.

    Returns:
        (u_w0, u_psi_bar, d_0, d_bar_0) in (rad/s, rad/s^2, rad/s^2, rad/s^2).
    """
    s = BikebotState(state)
    speed, steer, roll, roll_rate, pivot = s.speed, s.steer, s.roll, s.roll_rate, s.pivot
    w = eq.yaw_rate(p, speed, steer, roll)
    g_w = eq.gyro_gain(p, roll, roll_rate, w, pivot)
    g_psi = eq.yaw_accel_gain(p, roll)
    d_0 = u_psi_int - u_psi_ext
    k = g_psi / g_w
    lo, hi = pivot_rate_bounds(p, pivot)
    want = k * (np.abs(d_0) - p.eps_d)
    positive = k * d_0 > 0
    bound = where(positive, hi, -lo)
    magnitude = where(np.abs(want) < bound, np.abs(want), bound)
    u_w0 = where(np.abs(d_0) > p.eps_d, where(positive, magnitude, -magnitude), 0 * d_0)
    correction = gyro_yaw_accel_equivalent(p, state, u_w0)
    return u_w0, u_psi_int - correction, d_0, d_0 - correction


# ---------------------------------------------------------------------------
# Stationary orbital balance: Eqs. (28)-(31)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class OrbitGains:
    """Parameters of the orbital law of Eq. (31).

    Args:
        b: orbit parameter of Eq. (30), m/s^2 (> 0): on O_b the roll obeys
            xi_2' = -(b / h_b) sin(xi_1), a pendulum of angular frequency
            sqrt(b / h_b). The paper uses b = 1.
        amplitude: desired roll amplitude xi_1^* of the orbit, rad (>= 0;
            0 asks for the upright equilibrium, E_d = 0).
        energy_rate: 1/s (> 0), how fast Delta E decays near the orbit;
            sets kappa_2 (see :func:`orbit_kappas`) unless kappa_2 is given.
        centering_rate: 1/s (> 0), how fast the pivot error
            xi_3 + L xi_2 decays; sets kappa_1 unless kappa_1 is given. For
            an orbit it must be slower than the orbit's own frequency, or the
            centering chokes the energy pumping (docs/gyro.md). None (the
            default) takes ORBIT_CENTERING_RATE = 0.3 1/s for an orbit and
            UPRIGHT_CENTERING_RATE = 3 1/s for the upright regulation
            (amplitude 0), where holding the pivot on its invariant set
            matters more than moving the energy: the sampled region of
            attraction at standstill is 1.5 times larger (docs/roa.md).
        kappa_1, kappa_2: the gains of Eq. (31), > 0, or None (the default)
            to derive them from the two rates and the bikebot's parameters.
            The paper gives no values. kappa_1 = kappa_2 = 1 make a
            centering mode of about 270 1/s at twice Table 1's momentum:
            unstable at 100 Hz and, in continuous time, so fast that it holds
            v_g at zero and the energy barely moves.
        inertia: "plant" (default) or "paper". The paper derives Eq. (31) on
            Eq. (29), which takes the roll inertia as m_b h_b^2; the plant's is
            J_t = m_b h_b^2 + J_b + ... (12 % more for Table 1), so on the
            real roll dynamics E of the paper is not conserved on the orbit.
            "plant" puts J = J_t(0) where the derivation has m_b h_b^2 (in E,
            in L = (g + b) J / (I_z omega_s b) and in u_g's gain
            L b m_b h_b / J), which keeps E constant on O_b and Appendix C's
            dV1/dt = -(g + b) m_b h_b kappa_2 v_g^2 exact for
            J xi_2' = m_b g h_b sin xi_1 - I_z omega_s u_g. "paper" is
            Eq. (31) as printed (with the READING-NOTES readings).
    """

    b: float = 1.0
    amplitude: float = math.radians(2.0)
    energy_rate: float = 1.0
    centering_rate: float | None = None
    kappa_1: float | None = None
    kappa_2: float | None = None
    inertia: str = "plant"

    def __post_init__(self):
        for name in ("b", "energy_rate", "centering_rate", "kappa_1", "kappa_2"):
            v = getattr(self, name)
            if v is None and name != "b" and name != "energy_rate":
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"OrbitGains.{name} must be a finite number > 0, got {v!r}")
        a = self.amplitude
        if not (isinstance(a, (int, float)) and math.isfinite(a) and 0 <= a < math.pi / 2):
            raise ValueError(f"OrbitGains.amplitude must lie in [0, pi/2) rad, got {a!r}")
        if self.inertia not in ("plant", "paper"):
            raise ValueError(f"OrbitGains.inertia must be 'plant' or 'paper', got {self.inertia!r}")


#: Default centering rates (1/s) of OrbitGains: slow for an orbit, so that
#: the energy can move; faster for the upright regulation.
ORBIT_CENTERING_RATE = 0.3
UPRIGHT_CENTERING_RATE = 3.0


def centering_rate(g: OrbitGains) -> float:
    """The centering rate g asks for (its own, or the default for its kind)."""
    if g.centering_rate is not None:
        return g.centering_rate
    return ORBIT_CENTERING_RATE if g.amplitude > 0 else UPRIGHT_CENTERING_RATE


#: Roll amplitude (rad) at which the energy rate of the upright regulation
#: (amplitude 0, E_d = 0) is quoted: there Delta E = E and the damping
#: -(g + b) m_b h_b kappa_2 xi_2^2 E fades with the motion itself.
UPRIGHT_DESIGN_AMPLITUDE = math.radians(1.0)


def orbit_inertia(p: BikebotParams, g: OrbitGains) -> float:
    """The roll inertia J (kg m^2) the orbital law is built on: m_b h_b^2
    (Eq. 29, "paper") or J_t at zero pivot ("plant")."""
    return p.m_b * p.h_b**2 if g.inertia == "paper" else float(eq.roll_inertia(p, 0.0))


def orbit_constants(p: BikebotParams, g: OrbitGains):
    """(L, gamma) of Eq. (31): L = (g + b) J / (I_z omega_s b) (s), J as in
    :func:`orbit_inertia` (m_b h_b^2 in the paper), and gamma = g / (b I_z
    omega_s) (READING-NOTES; printed with L for I_z)."""
    momentum = p.I_z * p.omega_s
    if momentum <= 0:
        raise ValueError("the orbital law needs a spinning flywheel: BikebotParams.I_z * omega_s must be > 0")
    L = (p.g + g.b) * orbit_inertia(p, g) / (momentum * g.b)
    return L, p.g / (g.b * momentum)


def orbit_frequency(p: BikebotParams, g: OrbitGains) -> float:
    """Angular frequency sqrt(b m_b h_b / J) (rad/s) of small orbits on O_b."""
    return math.sqrt(g.b * p.m_b * p.h_b / orbit_inertia(p, g))


def _energy_rate_per_kappa_2(p: BikebotParams, g: OrbitGains) -> float:
    A = g.amplitude if g.amplitude > 0 else UPRIGHT_DESIGN_AMPLITUDE
    E_d = p.m_b * p.h_b * g.b * (1 - math.cos(A))
    return (p.g + g.b) * p.m_b * p.h_b * E_d / orbit_inertia(p, g)


def _centering_rate_per_kappa_12(p: BikebotParams, g: OrbitGains) -> float:
    momentum = p.I_z * p.omega_s
    if momentum <= 0:
        raise ValueError("the orbital law needs a spinning flywheel: BikebotParams.I_z * omega_s must be > 0")
    return p.g**2 * (p.g + g.b) * p.m_b * p.h_b / (g.b * momentum) ** 2


def orbit_kappas(p: BikebotParams, g: OrbitGains) -> tuple[float, float]:
    """(kappa_1, kappa_2) of Eq. (31): the given ones, or those that give the
    requested energy and centering rates (1/s).

    On the model J xi_2' = m_b g h_b sin xi_1 - I_z omega_s u_g that Eq. (31)
    is built on, with s = xi_3 + L xi_2 and K = (g + b) m_b h_b / (I_z
    omega_s):

        s' = -(g / b) K kappa_2 v_g        (the sin xi_1 terms cancel)
        E' = -(g + b) m_b h_b kappa_2 xi_2 v_g,
        v_g = xi_2 Delta E + gamma kappa_1 s.

    So the pivot error decays at the centering rate
    lambda_s = (g / b) K kappa_2 gamma kappa_1
             = g^2 (g + b) m_b h_b kappa_1 kappa_2 / (b I_z omega_s)^2,
    and, with s small, Delta E decays at (g + b) m_b h_b kappa_2 <xi_2^2>,
    where <xi_2^2> = E_d / J over a small orbit: the energy rate
    lambda_E = (g + b) m_b h_b kappa_2 E_d / J (quoted at 1 deg for the
    upright regulation, E_d = 0). The first equation is also why the
    centering must be slow: it drives v_g to zero, and E moves only through
    v_g. With lambda_s well below the orbit frequency, v_g keeps the pumping
    term xi_2 Delta E.
    """
    k2 = g.kappa_2 if g.kappa_2 is not None else g.energy_rate / _energy_rate_per_kappa_2(p, g)
    k1 = g.kappa_1 if g.kappa_1 is not None else centering_rate(g) / (_centering_rate_per_kappa_12(p, g) * k2)
    return float(k1), float(k2)


def orbit_rates(p: BikebotParams, g: OrbitGains) -> dict:
    """The time scales of the orbital loop (1/s): the energy and centering
    rates that :func:`orbit_kappas` gives, and the orbit's frequency."""
    k1, k2 = orbit_kappas(p, g)
    return {
        "energy_rate": k2 * _energy_rate_per_kappa_2(p, g),
        "centering_rate": k1 * k2 * _centering_rate_per_kappa_12(p, g),
        "orbit_frequency": orbit_frequency(p, g),
        "kappa_1": k1,
        "kappa_2": k2,
    }


def orbit_design_problems(p: BikebotParams, g: OrbitGains, period: float | None) -> list[str]:
    """Why the orbital law with these gains may not reach its orbit, as
    sentences (empty if none): a centering rate not below half the orbit
    frequency (it chokes the energy pumping), or a rate too fast for the
    sampling period (rate * period > 0.5)."""
    r = orbit_rates(p, g)
    problems = []
    if not orbit_requirements(p, g).feasible:
        problems.append(
            f"the orbit of {math.degrees(g.amplitude):.3g} deg is beyond what this flywheel "
            f"({p.I_z * p.omega_s:.3g} N m s) can hold within Eq. (21): at most "
            f"{math.degrees(max_orbit_amplitude(p, g)):.3g} deg (bikebot orbit-feasibility)"
        )
    if g.amplitude > 0 and r["centering_rate"] > 0.5 * r["orbit_frequency"]:
        problems.append(
            f"the pivot centering rate {r['centering_rate']:.3g} 1/s (kappa_1 = {r['kappa_1']:.3g}, "
            f"kappa_2 = {r['kappa_2']:.3g}) is not below half the orbit frequency "
            f"{r['orbit_frequency']:.3g} rad/s: it holds v_g at zero and the energy will hardly move"
        )
    if period is not None:
        for name in ("energy_rate", "centering_rate"):
            if r[name] * period > 0.5:
                problems.append(
                    f"the orbital law's {name.replace('_', ' ')} {r[name]:.3g} 1/s is too fast for a "
                    f"{period:g} s controller period (rate x period = {r[name] * period:.2g} > 0.5)"
                )
    return problems


def orbital_energy(p: BikebotParams, g: OrbitGains, roll, roll_rate):
    """E(xi) = 0.5 J xi_2^2 + m_b h_b b (1 - cos xi_1) (the factor b of
    READING-NOTES; J = m_b h_b^2 in the paper, see OrbitGains.inertia), and
    E_d = m_b h_b b (1 - cos xi_1^*), in J."""
    E = 0.5 * orbit_inertia(p, g) * roll_rate**2 + p.m_b * p.h_b * g.b * (1 - np.cos(roll))
    E_d = p.m_b * p.h_b * g.b * (1 - math.cos(g.amplitude))
    return E, E_d


def orbital_law(p: BikebotParams, g: OrbitGains, roll, roll_rate, pivot, *, gamma: float | None = None):
    """u_g of Eq. (31) and the pivot rate u_w = u_g / cos(phi_w).

        v_g = xi_2 Delta E + gamma kappa_1 (xi_3 + L xi_2),
        u_g = (L b m_b h_b / J) (sin xi_1 + kappa_2 v_g),

    which is (L b / h_b)(...) of the paper when J = m_b h_b^2.

    with xi = (roll, roll rate, sin(pivot)). Near the pivot's +-90 deg the
    division by cos(phi_w) is guarded: |cos| is floored at 0.05 (the rate
    limits of Eq. 21 cut in long before).

    ``gamma`` overrides the READING-NOTES value g / (b I_z omega_s), so the
    printed reading g / (b L omega_s) can be tried.

    Returns:
        (u_w, u_g, v_g) in (rad/s, 1/s, J/s).
    """
    L, gamma_rn = orbit_constants(p, g)
    gamma = gamma_rn if gamma is None else gamma
    E, E_d = orbital_energy(p, g, roll, roll_rate)
    xi3 = np.sin(pivot)
    k1, k2 = orbit_kappas(p, g)
    v_g = roll_rate * (E - E_d) + gamma * k1 * (xi3 + L * roll_rate)
    u_g = L * g.b * p.m_b * p.h_b / orbit_inertia(p, g) * (np.sin(roll) + k2 * v_g)
    c = np.cos(pivot)
    c = where(np.abs(c) < 0.05, 0.05 + 0 * c, c)
    return u_g / c, u_g, v_g


def predict_orbit_state(p: BikebotParams, state, pivot_rate, horizon):
    """(roll, roll rate, pivot) predicted ``horizon`` s ahead (first order,
    with the plant's roll acceleration at zero steering rate and the applied
    ``pivot_rate``): where the sampled or servo-lagged orbital law is
    evaluated, so that the gyro torque it asks for does not lag the roll
    (docs/gyro.md)."""
    s = BikebotState(state)
    speed, accel, steer, roll, roll_rate, pivot = s.speed, s.accel, s.steer, s.roll, s.roll_rate, s.pivot
    roll_accel = eq.roll_accel(p, speed, accel, steer, 0 * roll, roll, roll_rate, pivot, pivot_rate)
    return roll + horizon * roll_rate, roll_rate + horizon * roll_accel, pivot + horizon * pivot_rate


#: 1/s, how fast the stationary and transition modes return the steering to
#: zero (GyroBalancerController.k_steer's default).
STEER_RETURN_RATE = 2.0
#: A sampled orbital law looks this fraction of its period ahead: to the
#: middle of the interval over which the pivot rate is held.
HOLD_LAG_FRACTION = 0.5


def steer_return_rate(p: BikebotParams, steer, k_steer: float = STEER_RETURN_RATE):
    """Steering rate of the stationary mode (rad/s): -k_steer phi, within
    +-steer_rate_max and the steering stops. Floats or batches."""
    return eq.stopped_rate(steer, clip_symmetric(-k_steer * steer, p.steer_rate_max), p.steer_max)


def stationary_command(p: BikebotParams, gains, orbit: OrbitGains, state, ref, pivot_rate_prev, horizon):
    """(jerk, u_w_cmd) of the stationary and transition modes, batched like
    everything here: the along-track part of the tracking law (u_r^ext of
    Eq. 7, defined at standstill, so the speed follows the reference) and
    the orbital law's pivot rate, evaluated on :func:`predict_orbit_state`
    ``horizon`` s ahead (0: at the state). The pivot limits are applied
    afterwards (GyroBalancerController: limit_pivot_rate)."""
    from bikebot_drake.controllers import eic_laws as laws  # eic_laws does not import this module

    e = laws.tracking_errors(laws.external_state(p, state), ref)
    u_N = laws.external_jerk(gains, e, stack([ref[6], ref[7]]))
    s = BikebotState(state)
    w = eq.yaw_rate(p, s.speed, s.steer, s.roll)
    jerk = laws.external_speed_input(s.speed, s.accel, s.yaw, w, u_N)
    roll, rate, pivot = predict_orbit_state(p, state, pivot_rate_prev, horizon)
    return jerk, orbital_law(p, orbit, roll, rate, pivot)[0]


def orbital_lyapunov(p: BikebotParams, g: OrbitGains, roll, roll_rate, pivot):
    """V1 of Appendix C: 0.5 Delta E^2 + 0.5 kappa_1 (xi_3 + L xi_2)^2."""
    L, _ = orbit_constants(p, g)
    E, E_d = orbital_energy(p, g, roll, roll_rate)
    k1, _ = orbit_kappas(p, g)
    return 0.5 * (E - E_d) ** 2 + 0.5 * k1 * (np.sin(pivot) + L * roll_rate) ** 2


def simplified_roll_dynamics(p: BikebotParams, roll, u_g, inertia: float | None = None):
    """xi_2' of the simplified model Eq. (29): (m_b g h_b sin xi_1 -
    I_z omega_s u_g) / J (rad/s^2), J = m_b h_b^2 as in the paper unless
    given."""
    J = p.m_b * p.h_b**2 if inertia is None else inertia
    return (p.m_b * p.g * p.h_b * np.sin(roll) - p.I_z * p.omega_s * u_g) / J


# ---------------------------------------------------------------------------
# Orbit feasibility
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class OrbitRequirement:
    """What holding the orbit O_b of roll amplitude A asks of the pivot, on
    the orbit (xi_3 + L xi_2 = 0, the invariant set of Lemma 2).

    pivot_max: largest |phi_w| (rad; nan when |sin phi_w| would exceed 1).
    pivot_rate_max: largest |u_w| (rad/s).
    pivot_accel_max: largest |phi_w''| (rad/s^2).
    sin_pivot_max: largest |sin phi_w| = L A_rate, with A_rate the largest
        roll rate on the orbit (the READING-NOTES estimate).
    roll_rate_max: rad/s.
    feasible: within phi_w^max, u_w^max and gamma_w^max.
    """

    amplitude: float
    pivot_max: float
    pivot_rate_max: float
    pivot_accel_max: float
    sin_pivot_max: float
    roll_rate_max: float
    feasible: bool


def orbit_requirements(p: BikebotParams, g: OrbitGains, amplitude: float | None = None, n: int = 721):
    """Sample the orbit of amplitude A (default ``g.amplitude``) and return
    the pivot's angle, rate and acceleration it needs (OrbitRequirement).

    On O_b (Eq. 30) the roll is a pendulum: xi_2^2 = 2 w (cos xi_1 - cos A)
    with w = b m_b h_b / J (b / h_b in the paper). On O_g, sin(phi_w) =
    -L xi_2, so u_g = L w sin xi_1, u_w = u_g / cos(phi_w), and phi_w'' =
    d u_w / dt.
    """
    A = g.amplitude if amplitude is None else float(amplitude)
    L, _ = orbit_constants(p, g)
    w = g.b * p.m_b * p.h_b / orbit_inertia(p, g)  # squared frequency of the orbit
    roll = A * np.sin(np.linspace(-np.pi / 2, np.pi / 2, n))
    rate = np.sqrt(np.maximum(2 * w * (np.cos(roll) - math.cos(A)), 0.0))
    s = L * rate
    rate_max = float(rate.max()) if A > 0 else 0.0
    if s.max() >= 1.0:
        return OrbitRequirement(A, math.nan, math.inf, math.inf, float(s.max()), rate_max, False)
    c = np.sqrt(1 - s**2)
    u_g = L * w * np.sin(roll)
    u_w = u_g / c
    # phi_w'' = d/dt (u_g / c), with sin(phi_w) = -L xi_2, (sin phi_w)' = u_g,
    # d u_g/dt = L w cos(xi_1) xi_2 and d c/dt = -sin(phi_w) u_g / c:
    # phi_w'' = L xi_2 (w cos(xi_1) / c - u_g^2 / c^3), the same magnitude on
    # both halves of the orbit (xi_2 = +-rate).
    accel = L * rate * (w * np.cos(roll) / c - u_g**2 / c**3)
    pivot = np.arcsin(s)
    req = OrbitRequirement(
        amplitude=A,
        pivot_max=float(pivot.max()),
        pivot_rate_max=float(np.abs(u_w).max()),
        pivot_accel_max=float(np.abs(accel).max()),
        sin_pivot_max=float(s.max()),
        roll_rate_max=rate_max,
        feasible=bool(
            pivot.max() <= p.phi_w_max
            and np.abs(u_w).max() <= p.u_w_max
            and np.abs(accel).max() <= p.gamma_w_max
        ),
    )
    return req


def max_orbit_amplitude(p: BikebotParams, g: OrbitGains, tol: float = 1e-6) -> float:
    """Largest roll amplitude (rad) whose orbit the flywheel can hold within
    Eq. (21) (bisection on :func:`orbit_requirements`; 0 if none)."""
    lo, hi = 0.0, math.radians(45.0)
    if orbit_requirements(p, g, hi).feasible:
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if orbit_requirements(p, g, mid).feasible else (lo, mid)
    return lo


def momentum_for_orbit(p: BikebotParams, g: OrbitGains, amplitude: float | None = None) -> float:
    """Smallest flywheel momentum I_z omega_s (N m s) that holds the orbit of
    ``amplitude`` (default g.amplitude) within Eq. (21), at the given I_z
    (omega_s scaled)."""
    A = g.amplitude if amplitude is None else amplitude

    def ok(h):
        return orbit_requirements(p.replace(omega_s=h / p.I_z), g, A).feasible

    if A <= 0:
        return 0.0  # the upright equilibrium needs no swing
    lo, hi = 1e-3, 1.0
    if ok(lo):
        return lo
    while not ok(hi):
        lo, hi = hi, hi * 2
        if hi > 1e5:
            raise ValueError(
                f"no flywheel momentum below 1e5 N m s holds an orbit of {math.degrees(A):.2f} deg"
            )
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi
