"""GyroBalancerController: the gyrobalancer's laws and the low-speed control,
composed into the plant's actuation according to the supervisor's mode."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from bikebot_drake.controllers import eic_laws as laws
from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES, EicGains
from bikebot_drake.controllers.gyro_laws import (
    OrbitGains,
    gyro_enhanced_tracking,
    gyro_yaw_accel_equivalent,
    orbit_design_problems,
    orbital_energy,
    orbital_law,
    pivot_rate_bounds,
)
from bikebot_drake.controllers.supervisor import MOVING, TRANSITION, SwitchConfig
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, STATE_NAMES
from bikebot_drake.trajectories.source import REFERENCE_NAMES

MOVING_LAWS = ("C", "Cbar")

#: Diagnostics of GyroBalancerController, in order.
GYRO_DIAGNOSTIC_NAMES = (
    "u_w_cmd",  # pivot rate the active law asks for, rad/s
    "u_w",  # pivot rate applied: Eq. (21) bound, then the acceleration limit, rad/s
    "d_0",  # Eq. (19), rad/s^2 (moving mode)
    "d_bar_0",  # Eq. (20) with the applied u_w, rad/s^2 (moving mode)
    "u_psi_bar",  # corrected yaw acceleration of Eq. (23), rad/s^2 (moving mode)
    "energy",  # E of the orbital law, J
    "energy_target",  # E_d, J
    "mode",  # supervisor mode used
)


def limit_pivot_rate(p: BikebotParams, pivot, u_w_cmd, u_w_prev, dt):
    """The pivot rate actually applied: the command clipped to f_wc^-(phi_w)
    <= u_w <= f_wc^+(phi_w) of Eq. (21), then changed by at most
    gamma_w^max dt from the previous sample. The acceleration limit has the
    last word: if the previous rate is above the bound (a sampled pivot
    braking along the continuous bound lags it slightly), the rate comes down
    at gamma_w^max rather than jumping; the plant's stop catches the rest."""
    lo, hi = pivot_rate_bounds(p, pivot)
    u = min(max(u_w_cmd, lo), hi)
    step = p.gamma_w_max * dt
    return min(max(u, u_w_prev - step), u_w_prev + step)


class GyroBalancerController(LeafSystem):
    """The gyrobalancer and the low-speed control (Secs. 3.2-3.4).

    Input ports:
        "state": BikebotPlant's state (or its measurement).
        "reference": TrajectorySource's 10-vector.
        "eic_actuation", "eic_diagnostics": the EicController's outputs
            (built with ``on_low_speed="idle"``).
        "mode": SwitchSupervisor's output.
    Output ports:
        "actuation": (jerk, steer_rate, pivot_rate) for the plant.
        "diagnostics": :data:`GYRO_DIAGNOSTIC_NAMES`.

    By mode:
        moving: jerk = u_r^ext; u_w = u_w^0 of Eq. (22) for "Cbar", or the
            pivot brought back to zero (u_w = -k_center phi_w) for "C"; the
            steering realises u-bar_psi = u_psi^int - g_w u_w / g_psi
            (Eq. 23), so the balancing torque is that of Eq. (14) whatever
            the pivot does (with u_w = 0 this is controller C exactly).
        stationary and transition: the gyro balances with the orbital law of
            Eq. (31); jerk is u_r^ext of Eq. (7), the along-track part of the
            tracking law (defined at standstill), so the speed follows the
            reference's profile; the steering is brought to zero, within the
            transition time after a switch back, then held there.
    The pivot rate always passes :func:`limit_pivot_rate` (Eq. 21 and the
    acceleration limit gamma_w^max); the steering rate is limited to
    +-steer_rate_max.

    Sampled every ``period`` s, 1 microsecond after the EIC controller and
    the supervisor, so it sees their outputs of the same sample (Drake
    computes simultaneous discrete updates from the same old state).
    """

    def __init__(
        self,
        params: BikebotParams | None = None,
        gains: EicGains | None = None,
        orbit: OrbitGains | None = None,
        switch: SwitchConfig | None = None,
        moving_law: str = "C",
        period: float = 0.01,
        k_center: float = 1.0,
        k_steer: float = 2.0,
    ):
        super().__init__()
        self.params = BikebotParams() if params is None else params
        self.gains = EicGains() if gains is None else gains
        self.orbit = OrbitGains() if orbit is None else orbit
        self.switch = SwitchConfig() if switch is None else switch
        if moving_law not in MOVING_LAWS:
            raise ValueError(
                f"GyroBalancerController.moving_law must be one of {MOVING_LAWS}, got {moving_law!r}"
            )
        for name, v in (("period", period), ("k_center", k_center), ("k_steer", k_steer)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"GyroBalancerController.{name} must be > 0, got {v!r}")
        self.moving_law, self.period, self.k_center, self.k_steer = moving_law, period, k_center, k_steer
        #: Why the orbital law may not reach its orbit (simulate() warns of them
        #: in the stationary and switching scenarios).
        self.orbit_problems = orbit_design_problems(self.params, self.orbit, period)
        self._x = self.DeclareVectorInputPort("state", len(STATE_NAMES))
        self._r = self.DeclareVectorInputPort("reference", len(REFERENCE_NAMES))
        self._ua = self.DeclareVectorInputPort("eic_actuation", len(ACTUATION_NAMES))
        self._ud = self.DeclareVectorInputPort("eic_diagnostics", len(DIAGNOSTIC_NAMES))
        self._mode = self.DeclareVectorInputPort("mode", 3)
        n_u, n_d = len(ACTUATION_NAMES), len(GYRO_DIAGNOSTIC_NAMES)
        self._n_u = n_u
        self._xd = self.DeclareDiscreteState(BasicVector(np.zeros(n_u + n_d)))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 1e-6, self._update)
        # So the held outputs (and the logged mode) are the law's from t = 0 on.
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclareVectorOutputPort(
            "actuation",
            n_u,
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._xd).value()[:n_u]),
            prerequisites_of_calc={self.discrete_state_ticket(self._xd)},
        )
        self.DeclareVectorOutputPort(
            "diagnostics",
            n_d,
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._xd).value()[n_u:]),
            prerequisites_of_calc={self.discrete_state_ticket(self._xd)},
        )

    def control(self, x, ref, eic_u, eic_d, mode, since, t, u_w_prev):
        """One sample of the law (pure in its arguments): (actuation, diagnostics)."""
        p = self.params
        speed, accel, yaw, steer, roll, roll_rate, pivot = x[3], x[4], x[2], x[5], x[6], x[7], x[8]
        d = dict(zip(DIAGNOSTIC_NAMES, eic_d, strict=True))
        E, E_d = orbital_energy(p, self.orbit, roll, roll_rate)
        d_0 = d_bar = u_bar = 0.0
        if mode == MOVING:
            jerk = float(eic_u[0])
            if self.moving_law == "Cbar":
                u_w_cmd, _, _, _ = gyro_enhanced_tracking(p, x, d["u_psi_int"], d["u_psi_ext"])
            else:
                u_w_cmd = -self.k_center * pivot
            u_w = limit_pivot_rate(p, pivot, float(u_w_cmd), u_w_prev, self.period)
            u_bar = d["u_psi_int"] - gyro_yaw_accel_equivalent(p, x, u_w)
            d_0, d_bar = d["u_psi_int"] - d["u_psi_ext"], u_bar - d["u_psi_ext"]
            steer_rate = eq.steer_rate_for_yaw_accel(p, speed, accel, steer, u_bar, roll, roll_rate)
        else:
            e = laws.tracking_errors(laws.external_state(p, x), ref)
            u_N = laws.external_jerk(self.gains, e, np.array(ref[6:8]))
            w = eq.yaw_rate(p, speed, steer, roll)
            jerk = float(laws.external_speed_input(speed, accel, yaw, w, u_N))
            u_w_cmd = float(orbital_law(p, self.orbit, roll, roll_rate, pivot)[0])
            u_w = limit_pivot_rate(p, pivot, u_w_cmd, u_w_prev, self.period)
            if mode == TRANSITION:
                remaining = max(self.switch.transition - (t - since), self.period)
                steer_rate = -steer / remaining
            else:
                steer_rate = -self.k_steer * steer
        steer_rate = float(np.clip(steer_rate, -p.steer_rate_max, p.steer_rate_max))
        steer_rate = float(eq.stopped_rate(steer, steer_rate, p.steer_max))
        diag = [u_w_cmd, u_w, d_0, d_bar, u_bar, E, E_d, float(mode)]
        return np.array([jerk, steer_rate, u_w]), np.array(diag, float)

    def _update(self, context, discrete_state):
        x = self._x.Eval(context)
        held = context.get_discrete_state(self._xd).value()
        mode, since, _ = self._mode.Eval(context)
        u, diag = self.control(
            x,
            self._r.Eval(context),
            self._ua.Eval(context),
            self._ud.Eval(context),
            int(mode),
            float(since),
            context.get_time(),
            float(held[2]),
        )
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(diag))):
            raise laws.NonFiniteInputError(["gyro controller output"], context.get_time())
        discrete_state.set_value(self._xd, np.concatenate([u, diag]))
