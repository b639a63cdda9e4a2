"""GyroBalancerController: the gyrobalancer's laws and the low-speed control,
composed into the plant's actuation according to the supervisor's mode."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from bikebot_drake.controllers import eic_laws as laws
from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES, EicGains
from bikebot_drake.controllers.gyro_laws import (
    HOLD_LAG_FRACTION,
    STEER_RETURN_RATE,
    OrbitGains,
    gyro_enhanced_tracking,
    gyro_yaw_accel_equivalent,
    limit_pivot_rate,
    orbit_design_problems,
    orbital_energy,
    pivot_rate_bounds,
    stationary_command,
    steer_return_rate,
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
    computes simultaneous discrete updates from the same old state). With
    ``period=None`` the laws run continuously and the pivot rate is the state
    of a servo with time constant ``pivot_time_constant`` (s) whose
    acceleration is clipped at gamma_w^max.
    """

    def __init__(
        self,
        params: BikebotParams | None = None,
        gains: EicGains | None = None,
        orbit: OrbitGains | None = None,
        switch: SwitchConfig | None = None,
        moving_law: str = "C",
        period: float | None = 0.01,
        k_center: float = 1.0,
        k_steer: float = STEER_RETURN_RATE,
        pivot_time_constant: float = 0.005,
        predict_lag: bool = True,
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
        checks = [("k_center", k_center), ("k_steer", k_steer), ("pivot_time_constant", pivot_time_constant)]
        if period is not None:
            checks.append(("period", period))
        for name, v in checks:
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"GyroBalancerController.{name} must be > 0, got {v!r}")
        self.moving_law, self.period, self.k_center, self.k_steer = moving_law, period, k_center, k_steer
        self.pivot_time_constant = pivot_time_constant
        self.predict_lag = bool(predict_lag)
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
        if period is None:
            self._declare_continuous(n_u, n_d)
            return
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

    def _declare_continuous(self, n_u, n_d):
        """period=None: the laws evaluated continuously. The pivot rate is then
        a state of a servo, u_w' = clip((f(u_w^cmd) - u_w) / tau, +-gamma_w^max)
        with f the Eq. (21) bound, so the acceleration limit holds by
        construction, as the sampled rate limiter makes it hold at 100 Hz."""
        self.DeclareContinuousState(1)
        self._cache = self.DeclareCacheEntry(
            "law",
            ValueProducer(
                allocate=AbstractValue.Make(BasicVector(n_u + n_d)).Clone, calc=self._calc_continuous
            ),
            {self.all_input_ports_ticket(), self.all_state_ticket(), self.time_ticket()},
        )
        self.DeclareVectorOutputPort(
            "actuation",
            n_u,
            lambda c, o: o.SetFromVector(self._cache.Eval(c).CopyToVector()[:n_u]),
            prerequisites_of_calc={self._cache.ticket()},
        )
        self.DeclareVectorOutputPort(
            "diagnostics",
            n_d,
            lambda c, o: o.SetFromVector(self._cache.Eval(c).CopyToVector()[n_u:]),
            prerequisites_of_calc={self._cache.ticket()},
        )

    def _evaluate(self, context, u_w_prev):
        mode, since, _ = self._mode.Eval(context)
        u, diag = self.control(
            self._x.Eval(context),
            self._r.Eval(context),
            self._ua.Eval(context),
            self._ud.Eval(context),
            int(mode),
            float(since),
            context.get_time(),
            u_w_prev,
        )
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(diag))):
            raise laws.NonFiniteInputError(["gyro controller output"], context.get_time())
        return u, diag

    def _calc_continuous(self, context, value):
        u_w = float(context.get_continuous_state_vector()[0])
        u, diag = self._evaluate(context, u_w)
        value.get_mutable_value().SetFromVector(np.concatenate([u, diag]))

    def DoCalcTimeDerivatives(self, context, derivatives):
        if self.period is not None:
            return  # sampled: no continuous state
        law = self._cache.Eval(context).CopyToVector()
        u_w = float(context.get_continuous_state_vector()[0])
        pivot = float(self._x.Eval(context)[8])
        lo, hi = pivot_rate_bounds(self.params, pivot)
        target = min(max(float(law[self._n_u]), lo), hi)  # diagnostics[0] is u_w_cmd
        rate = (target - u_w) / self.pivot_time_constant
        g = self.params.gamma_w_max
        derivatives.get_mutable_vector().SetAtIndex(0, min(max(rate, -g), g))

    def _applied(self, pivot, u_w_cmd, u_w_prev):
        """The pivot rate the plant gets: sampled, the command through
        :func:`limit_pivot_rate`; continuous, the servo's state u_w_prev."""
        if self.period is None:
            return u_w_prev
        return float(limit_pivot_rate(self.params, pivot, u_w_cmd, u_w_prev, self.period))

    @property
    def lag_horizon(self) -> float:
        """s the orbital law looks ahead (:func:`predict_orbit_state`): half a
        period, to the middle of the interval over which the pivot rate is
        held; continuous, the pivot servo's time constant; 0 with
        ``predict_lag=False``. A gyro torque that lags the law pumps energy
        into the roll: without the prediction, 100 Hz left the orbit's energy
        4-6 % high (docs/gyro.md)."""
        if not self.predict_lag:
            return 0.0
        return self.pivot_time_constant if self.period is None else HOLD_LAG_FRACTION * self.period

    def control(self, x, ref, eic_u, eic_d, mode, since, t, u_w_prev):
        """One evaluation of the law (pure in its arguments): (actuation,
        diagnostics). ``u_w_prev`` is the previous sample's pivot rate, or the
        servo's state when continuous."""
        p = self.params
        speed, accel, steer, roll, roll_rate, pivot = x[3], x[4], x[5], x[6], x[7], x[8]
        d = dict(zip(DIAGNOSTIC_NAMES, eic_d, strict=True))
        E, E_d = orbital_energy(p, self.orbit, roll, roll_rate)
        d_0 = d_bar = u_bar = 0.0
        if mode == MOVING:
            jerk = float(eic_u[0])
            if self.moving_law == "Cbar":
                u_w_cmd, _, _, _ = gyro_enhanced_tracking(p, x, d["u_psi_int"], d["u_psi_ext"])
            else:
                u_w_cmd = -self.k_center * pivot
            u_w = self._applied(pivot, float(u_w_cmd), u_w_prev)
            u_bar = d["u_psi_int"] - gyro_yaw_accel_equivalent(p, x, u_w)
            d_0, d_bar = d["u_psi_int"] - d["u_psi_ext"], u_bar - d["u_psi_ext"]
            steer_rate = eq.steer_rate_for_yaw_accel(p, speed, accel, steer, u_bar, roll, roll_rate)
        else:
            jerk, u_w_cmd = stationary_command(p, self.gains, self.orbit, x, ref, u_w_prev, self.lag_horizon)
            jerk, u_w_cmd = float(jerk), float(u_w_cmd)
            u_w = self._applied(pivot, u_w_cmd, u_w_prev)
            if mode == TRANSITION:
                remaining = max(self.switch.transition - (t - since), self.period or 0.01)
                steer_rate = -steer / remaining
            else:
                steer_rate = float(steer_return_rate(p, steer, self.k_steer))
        steer_rate = float(np.clip(steer_rate, -p.steer_rate_max, p.steer_rate_max))
        steer_rate = float(eq.stopped_rate(steer, steer_rate, p.steer_max))
        diag = [u_w_cmd, u_w, d_0, d_bar, u_bar, E, E_d, float(mode)]
        return np.array([jerk, steer_rate, u_w]), np.array(diag, float)

    def _update(self, context, discrete_state):
        held = context.get_discrete_state(self._xd).value()
        # The first periodic update (1 us in) replaces the initialisation's,
        # which saw the other controllers before their own initialisation: it
        # starts from the pivot at rest again, so the pivot gets one
        # acceleration-limited step at t = 0, not two.
        first = context.get_time() < 0.5 * self.period
        u, diag = self._evaluate(context, 0.0 if first else float(held[2]))
        discrete_state.set_value(self._xd, np.concatenate([u, diag]))
