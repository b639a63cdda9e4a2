"""The switching speeds v1* and v2* (Sec. 3.4) and the torques of Fig. 4.

Criteria (docs/roa.md):

- v1* (stationary -> moving): the lowest speed on the grid from which on
  (at it and at every higher grid speed) the set of states the stationary
  controller produces lies inside the sampled region of attraction of the
  steering controller C. That set is the filled roll orbit of amplitude
  ``orbit_amplitude + margin_roll`` (the pendulum of Eq. 30: rate^2 <=
  2 w (cos roll - cos A), w = b m_b h_b / J_t), sampled on a polar grid,
  with the steering and the pivot at zero as at the switch.
- v2* (moving -> stationary): the paper's words, "the steering-induced
  balance torque is negligible beside the gyro's", as a ratio the user
  sets: the speed at which tau_s of Sec. 3.4 at the steering angle
  ``steer_limit`` has fallen to ``torque_ratio`` times the gyro's capacity
  I_z omega_s u_w^max (ratio 1: the steering's torque no longer exceeds the
  gyro's), provided the state at the switch (roll and roll rate within
  +-switch_roll, +-switch_rate of upright) lies inside the sampled region of
  the gyro's upright regulation. None when it does not: the hand-over is
  then not safe at any speed.

:func:`v1_against_margin` and :func:`v2_against_ratio` give the two speeds
as functions of their criteria (the figure of viz/switching_speeds.py).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq


@dataclass(frozen=True)
class SwitchCriteria:
    """Options of the v1*/v2* criteria.

    Args:
        orbit_amplitude: rad, roll amplitude the stationary controller
            produces (the paper's Fig. 11: within +-1 deg).
        margin_roll: rad, added to the orbit's amplitude (v1*).
        switch_roll: rad, half-width of the switch state's roll box (v2*).
        switch_rate: rad/s, half-width of the switch state's roll-rate box (v2*).
        steer_limit: rad, steering angle at which tau_s is the steering's
            capacity (v2*); the paper's Fig. 4 shows 5, 10 and 20 deg.
        orbit_b: m/s^2, the orbit parameter b of Eq. (30).
        torque_ratio: tau_s / (I_z omega_s u_w^max) (1) below which the
            steering's balance torque counts as negligible beside the
            gyro's (v2*), > 0.
    """

    orbit_amplitude: float = math.radians(1.0)
    margin_roll: float = math.radians(1.0)
    switch_roll: float = math.radians(0.5)
    switch_rate: float = math.radians(1.0)
    steer_limit: float = math.radians(20.0)
    orbit_b: float = 1.0
    torque_ratio: float = 1.0

    def __post_init__(self):
        for name in ("orbit_amplitude", "margin_roll", "switch_roll", "switch_rate", "orbit_b"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"SwitchCriteria.{name} must be a finite number >= 0, got {v!r}")
        r = self.torque_ratio
        if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
            raise ValueError(f"SwitchCriteria.torque_ratio must be a finite number > 0, got {r!r}")
        s = self.steer_limit
        if not (isinstance(s, (int, float)) and 0 < s < math.pi / 2):
            raise ValueError(f"SwitchCriteria.steer_limit must lie in (0, pi/2) rad, got {s!r}")


def steering_torque_curve(p: BikebotParams, speeds, steer):
    """tau_s of Sec. 3.4 (N m) at zero roll, for speeds (m/s) and a steering
    angle (rad): :func:`bikebot_drake.plant.equations.steering_torque`."""
    speeds = np.asarray(speeds, float)
    return eq.steering_torque(p, speeds, steer + 0 * speeds, 0 * speeds)


def capacity_crossing_speed(p: BikebotParams, steer_limit: float, torque_ratio: float = 1.0) -> float:
    """Speed (m/s) at which tau_s(v, steer_limit) equals ``torque_ratio``
    times I_z omega_s u_w^max, by bisection on :func:`steering_torque_curve`
    (tau_s grows with v above the trail's sign change). nan when no speed up
    to v_max reaches it."""
    cap = torque_ratio * float(eq.gyro_torque_capacity(p))
    f = lambda v: float(steering_torque_curve(p, v, steer_limit)) - cap  # noqa: E731
    lo, hi = math.sqrt(p.g * p.l_t * p.l_b / (p.h_b * math.cos(p.eps))), p.v_max
    if f(hi) < 0:
        return math.nan
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return 0.5 * (lo + hi)


def stationary_states(p: BikebotParams, crit: SwitchCriteria, n: int = 24) -> np.ndarray:
    """(roll rad, roll_rate rad/s) samples, shape (2, m), of the filled orbit
    of amplitude orbit_amplitude + margin_roll (Eq. 30 on J_t(0))."""
    A = crit.orbit_amplitude + crit.margin_roll
    w = crit.orbit_b * p.m_b * p.h_b / float(eq.roll_inertia(p, 0.0))
    pts = [(0.0, 0.0)]
    for a in np.linspace(0, A, n // 3 + 1)[1:]:  # nested orbits fill the set
        for th in np.linspace(0, 2 * np.pi, n, endpoint=False):
            roll = a * math.cos(th)
            rate = math.sqrt(max(2 * w * (math.cos(roll) - math.cos(a)), 0.0))
            pts.append((roll, math.copysign(rate, math.sin(th))))
    return np.array(pts).T


def switch_states(crit: SwitchCriteria, n: int = 9) -> np.ndarray:
    """(roll, roll_rate) samples (2, n^2) of the box at the moving -> stationary switch."""
    r = np.linspace(-crit.switch_roll, crit.switch_roll, n)
    w = np.linspace(-crit.switch_rate, crit.switch_rate, n)
    R, W = np.meshgrid(r, w)
    return np.array([R.ravel(), W.ravel()])


def _v1_star(p: BikebotParams, eic_regions: dict, crit: SwitchCriteria):
    """(v1* or None, {speed: stationary set inside the EIC region})."""
    S1 = stationary_states(p, crit)
    speeds = sorted(eic_regions)
    inside = {v: bool(eic_regions[v] is not None and eic_regions[v].contains(*S1).all()) for v in speeds}
    v1 = None
    for v in reversed(speeds):
        if not inside[v]:
            break
        v1 = v
    return v1, inside


def choose_switch_speeds(p: BikebotParams, eic_regions: dict, gyro_region, crit: SwitchCriteria) -> dict:
    """v1* and v2* by the criteria of this module.

    Args:
        eic_regions: {speed m/s: RoaResult or None (EIC cannot run there)}.
        gyro_region: RoaResult of the gyro's upright regulation.
        crit: SwitchCriteria.

    Returns:
        dict with v1_star_mps (None if no grid speed qualifies),
        v2_star_mps (None if the switch state is outside the gyro's region),
        the capacity-crossing speed, the gyro capacity (N m), and per speed
        whether the stationary set lies inside the EIC region.
    """
    speeds = sorted(eic_regions)
    v1, inside = _v1_star(p, eic_regions, crit)
    crossing = capacity_crossing_speed(p, crit.steer_limit, crit.torque_ratio)
    S2 = switch_states(crit)
    gyro_ok = bool(gyro_region is not None and gyro_region.contains(*S2).all())
    v2 = crossing if (gyro_ok and math.isfinite(crossing)) else None
    return {
        "v1_star_mps": v1,
        "v2_star_mps": v2,
        "capacity_crossing_mps": crossing if math.isfinite(crossing) else None,
        "gyro_capacity_Nm": float(eq.gyro_torque_capacity(p)),
        "switch_state_inside_gyro_region": gyro_ok,
        "stationary_set_inside_eic_region": {f"{v:g}": inside[v] for v in speeds},
        "v1_criterion": {
            "stationary_set_amplitude_deg": math.degrees(crit.orbit_amplitude + crit.margin_roll),
            "orbit_amplitude_deg": math.degrees(crit.orbit_amplitude),
            "margin_deg": math.degrees(crit.margin_roll),
        },
        "v2_criterion": {
            "torque_ratio": crit.torque_ratio,
            "steer_limit_deg": math.degrees(crit.steer_limit),
            "steering_torque_at_v2_Nm": crit.torque_ratio * float(eq.gyro_torque_capacity(p)),
            "switch_roll_deg": math.degrees(crit.switch_roll),
            "switch_rate_deg_s": math.degrees(crit.switch_rate),
        },
    }


def v1_against_margin(p: BikebotParams, eic_regions: dict, crit: SwitchCriteria, margins) -> list:
    """v1* (m/s, None where no grid speed qualifies) for each roll margin
    (rad) on the same regions: [{"margin_deg", "stationary_set_amplitude_deg",
    "v1_star_mps"}]."""
    out = []
    for m in margins:
        c = dataclasses.replace(crit, margin_roll=float(m))
        v1, _ = _v1_star(p, eic_regions, c)
        out.append(
            {
                "margin_deg": round(math.degrees(m), 9),
                "stationary_set_amplitude_deg": round(math.degrees(c.orbit_amplitude + c.margin_roll), 9),
                "v1_star_mps": v1,
            }
        )
    return out


def v2_against_ratio(p: BikebotParams, ratios, steer_limits) -> list:
    """The capacity-crossing speed (m/s, None beyond v_max) for each torque
    ratio and steering angle (rad): [{"torque_ratio", "steer_limit_deg",
    "v2_mps"}]; the v2* criterion before its gyro-region condition."""
    out = []
    for s in steer_limits:
        for r in ratios:
            v = capacity_crossing_speed(p, float(s), float(r))
            out.append(
                {
                    "torque_ratio": float(r),
                    "steer_limit_deg": math.degrees(s),
                    "v2_mps": v if math.isfinite(v) else None,
                }
            )
    return out
