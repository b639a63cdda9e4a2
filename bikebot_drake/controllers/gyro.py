"""The gyrobalancer's laws and the low-speed control as one pure law
(:class:`GyroLaw`), composed into the plant's actuation by the supervisor's
mode, and its Drake system."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.containers import namedview

from bikebot_drake._compile import CompiledDomainError
from bikebot_drake._math import clip_symmetric, where
from bikebot_drake._templates import quick_scope_lookup
from bikebot_drake.controllers.eic import EicDiagnostics
from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES, EicGains, _value
from bikebot_drake.controllers.gyro_compiled import compiled_gyro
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
from bikebot_drake.controllers.law import Law, check_period, is_float_vector, law_system
from bikebot_drake.controllers.supervisor import (
    MODE_VECTOR_NAMES,
    MOVING,
    TRANSITION,
    ModeVector,
    SwitchConfig,
)
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, STATE_NAMES, BikebotActuation, BikebotState
from bikebot_drake.trajectories.source import REFERENCE_NAMES

MOVING_LAWS = ("C", "Cbar")

#: Diagnostics of the gyro law, in order.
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
GyroDiagnostics = namedview("GyroDiagnostics", GYRO_DIAGNOSTIC_NAMES)
GyroMemory = namedview("GyroMemory", ("pivot_rate",))


class GyroLaw(Law):
    """The gyrobalancer and the low-speed control (Secs. 3.2-3.4), pure.

    Inputs: "state", "reference", "eic_actuation" and "eic_diagnostics" (the
    EIC law's outputs, built with ``on_low_speed="idle"``), "mode" (the
    supervisor's :data:`MODE_VECTOR_NAMES`). Outputs: "actuation" (jerk,
    steer_rate, pivot_rate) and "diagnostics" (:data:`GYRO_DIAGNOSTIC_NAMES`).
    Memory: ``pivot_rate`` (rad/s), the applied pivot rate of the last
    sample (sampled), or the pivot servo's state (``period=None``).

    By mode, chosen elementwise with ``where``:
        moving: jerk = u_r^ext; u_w = u_w^0 of Eq. (22) for "Cbar", or the
            pivot brought back to zero (u_w = -k_center phi_w) for "C"; the
            steering realises u-bar_psi = u_psi^int - g_w u_w / g_psi
            (Eq. 23), so the balancing torque is that of Eq. (14) whatever
            the pivot does (with u_w = 0 this is controller C exactly).
        stationary and transition: the gyro balances with the orbital law of
            Eq. (31); jerk is u_r^ext of Eq. (7), the along-track part of the
            tracking law (defined at standstill); the steering is brought to
            zero, within the transition time after a switch back, then held.
    The pivot rate always passes :func:`limit_pivot_rate` (Eq. 21 and
    gamma_w^max) when sampled; continuous, it is the state of a servo with
    time constant ``pivot_time_constant`` (s) whose acceleration is clipped
    at gamma_w^max, or, with ``pivot_servo=False``, the command within the
    Eq. (21) bounds itself (the ideal pivot of the continuous-time
    linearization, docs/linearization.md). The steering rate is limited to
    +-steer_rate_max.

    Args:
        params, gains, orbit, switch: BikebotParams, EicGains, OrbitGains,
            SwitchConfig.
        moving_law: "C" or "Cbar".
        period: s the law is sampled at, or None (continuous).
        k_center: 1/s, pivot centring under "C".
        k_steer: 1/s, steering return in the stationary mode.
        pivot_time_constant: s, of the continuous pivot servo.
        predict_lag: evaluate the orbital law :attr:`lag_horizon` ahead.
        pivot_servo: with ``period=None`` only: True runs the pivot through
            the servo (a continuous state); False applies the command within
            Eq. (21) at once, with no lag and no acceleration limit, and no
            memory.
    """

    name = "gyro_controller"
    inputs = {
        "state": STATE_NAMES,
        "reference": REFERENCE_NAMES,
        "eic_actuation": ACTUATION_NAMES,
        "eic_diagnostics": DIAGNOSTIC_NAMES,
        "mode": MODE_VECTOR_NAMES,
    }
    outputs = {"actuation": ACTUATION_NAMES, "diagnostics": GYRO_DIAGNOSTIC_NAMES}
    memory_names = GyroMemory.get_fields()
    continuous_memory = True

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
        pivot_servo: bool = True,
    ):
        self.params = BikebotParams() if params is None else params
        self.gains = EicGains() if gains is None else gains
        self.orbit = OrbitGains() if orbit is None else orbit
        self.switch = SwitchConfig() if switch is None else switch
        if moving_law not in MOVING_LAWS:
            raise ValueError(
                f"GyroBalancerController.moving_law must be one of {MOVING_LAWS}, got {moving_law!r}"
            )
        for name, v in (
            ("k_center", k_center),
            ("k_steer", k_steer),
            ("pivot_time_constant", pivot_time_constant),
        ):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"GyroBalancerController.{name} must be > 0, got {v!r}")
        check_period("GyroBalancerController", period)
        self.moving_law, self.period, self.k_center, self.k_steer = moving_law, period, k_center, k_steer
        self.pivot_time_constant = pivot_time_constant
        self.predict_lag = bool(predict_lag)
        self.pivot_servo = bool(pivot_servo)
        if period is None and not self.pivot_servo:
            self.continuous_memory = False  # the memory stays at its initial 0
        #: Why the orbital law may not reach its orbit (run() warns of them).
        self.orbit_problems = orbit_design_problems(self.params, self.orbit, period)
        self._compiled = None  # the compiled float path, built on the first float call

    @property
    def lag_horizon(self) -> float:
        """s the orbital law looks ahead (:func:`predict_orbit_state`): half a
        period, to the middle of the interval over which the pivot rate is
        held; continuous, the pivot servo's time constant; 0 with
        ``predict_lag=False`` or without the servo (nothing lags). A gyro
        torque that lags the law pumps energy into the roll (docs/gyro.md)."""
        if not self.predict_lag or (self.period is None and not self.pivot_servo):
            return 0.0
        return self.pivot_time_constant if self.period is None else HOLD_LAG_FRACTION * self.period

    def control(self, x, ref, eic_u, eic_d, mode, since, t, u_w_prev):
        """(actuation, diagnostics) at one evaluation; ``u_w_prev`` is the
        previous sample's applied pivot rate (or the servo's state)."""
        p = self.params
        s = BikebotState(x)
        speed, accel, steer, roll, roll_rate, pivot = s.speed, s.accel, s.steer, s.roll, s.roll_rate, s.pivot
        d_eic = EicDiagnostics(eic_d)
        u_psi_int, u_psi_ext = (
            d_eic.u_psi_int,
            d_eic.u_psi_ext,
        )
        mode_v = np.round(_value(mode))
        moving, transition = mode_v == MOVING, mode_v == TRANSITION
        zero = 0 * roll
        E, E_d = orbital_energy(p, self.orbit, roll, roll_rate)
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.moving_law == "Cbar":
                cmd_moving = gyro_enhanced_tracking(p, x, u_psi_int, u_psi_ext)[0]
            else:
                cmd_moving = -self.k_center * pivot
            jerk_st, cmd_st = stationary_command(
                p, self.gains, self.orbit, x, ref, u_w_prev, self.lag_horizon
            )
            u_w_cmd = where(moving, cmd_moving, cmd_st)
            if self.period is None and not self.pivot_servo:
                lo, hi = pivot_rate_bounds(p, pivot)
                u_w = where(u_w_cmd > hi, hi + zero, where(u_w_cmd < lo, lo + zero, u_w_cmd))
            elif self.period is None:
                u_w = u_w_prev + zero  # the servo's state
            else:
                u_w = limit_pivot_rate(p, pivot, u_w_cmd, u_w_prev, self.period)
            u_bar = u_psi_int - gyro_yaw_accel_equivalent(p, x, u_w)
            # At standstill the moving branch divides by zero; where() drops it.
            rate_moving = eq.steer_rate_for_yaw_accel(p, speed, accel, steer, u_bar, roll, roll_rate)
            remaining = self.switch.transition - (t - _value(since))
            remaining = np.maximum(remaining, self.period or 0.01)
            rate_stationary = steer_return_rate(p, steer, self.k_steer)
            if self.switch.transition_steer == "ramp":
                rate_transition = -steer / remaining
            else:
                rate_transition = rate_stationary
            steer_rate = where(moving, rate_moving, where(transition, rate_transition, rate_stationary))
        steer_rate = eq.stopped_rate(steer, clip_symmetric(steer_rate, p.steer_rate_max), p.steer_max)
        jerk = where(moving, BikebotActuation(eic_u).jerk, jerk_st)
        diag = [
            u_w_cmd,
            u_w,
            where(moving, u_psi_int - u_psi_ext, zero),
            where(moving, u_bar - u_psi_ext, zero),
            where(moving, u_bar, zero),
            E,
            E_d + zero,  # a float: broadcast, so a batch stacks
            mode_v + zero,
        ]
        return np.array([jerk, steer_rate, u_w]), np.array(diag)

    def __call__(self, time, inputs, memory):
        t = float(_value(time))
        prev = GyroMemory(memory).pivot_rate
        if self.period is not None and t < 0.5 * self.period:
            # The first periodic update (1 us in) replaces the initialisation's,
            # which saw the other controllers before their own initialisation: it
            # starts from the pivot at rest again, so the pivot gets one
            # acceleration-limited step at t = 0, not two.
            prev = 0 * prev
        mode = ModeVector(inputs["mode"])
        args = (
            inputs["state"], inputs["reference"], inputs["eic_actuation"], inputs["eic_diagnostics"],
            mode.mode, mode.since, t, prev,
        )  # fmt: skip
        fast = self._float_control(args)
        u, d = self.control(*args) if fast is None else fast
        new_memory = np.array([u[2]]) if self.period is not None else np.asarray(memory)
        return {"actuation": u, "diagnostics": d}, new_memory

    def _float_control(self, args):
        """``control(*args)`` on the compiled path (:mod:`.gyro_compiled`) when
        every argument is a float (a Drake float sample), or None where the
        generic path runs: compiling off, batches, AutoDiffXd, non-finite
        inputs, a domain error of the generated Python."""
        vectors, scalars = args[:4], args[4:]
        sizes = (9, 10, 3, len(DIAGNOSTIC_NAMES))
        if not (
            all(is_float_vector(v, n) for v, n in zip(vectors, sizes, strict=True))
            and all(type(a) in (float, np.float64) for a in scalars)
        ):
            return None
        if self._compiled is None:
            self._compiled = compiled_gyro(self) or False
        if not self._compiled:
            return None
        try:
            return self._compiled(*args)
        except CompiledDomainError:
            return None

    def __getstate__(self):
        # the compiled function is a cache, rebuilt on the first float call
        return {**self.__dict__, "_compiled": None}

    def memory_rate(self, time, inputs, memory, outputs):
        """The continuous pivot servo: u_w' = clip((f(u_w^cmd) - u_w) / tau,
        +-gamma_w^max), f the Eq. (21) bound, so the acceleration limit holds
        by construction, as the sampled limiter makes it hold at 100 Hz."""
        p = self.params
        lo, hi = pivot_rate_bounds(p, BikebotState(inputs["state"]).pivot)
        cmd = GyroDiagnostics(outputs["diagnostics"]).u_w_cmd
        target = np.minimum(np.maximum(cmd, lo), hi)
        rate = (target - GyroMemory(memory).pivot_rate) / self.pivot_time_constant
        return np.array([np.minimum(np.maximum(rate, -p.gamma_w_max), p.gamma_w_max)])


#: s, 1 microsecond after the EIC law and the supervisor, so the gyro law
#: sees their outputs of the same sample.
GYRO_OFFSET = 1e-6


def _gyro_controller(*args, **kwargs):
    """The gyro law as a Drake system: :class:`GyroLaw` (same arguments) in
    a :class:`SampledLaw_`, sampled :data:`GYRO_OFFSET` s after the EIC
    controller and the supervisor. Input ports "state", "reference",
    "eic_actuation", "eic_diagnostics", "mode"; output ports "actuation" and
    "diagnostics". Float and AutoDiffXd."""
    law = GyroLaw(*args, **kwargs)
    return law, law.period, GYRO_OFFSET if law.period is not None else 0.0


GyroBalancerController_ = law_system("GyroBalancerController_", _gyro_controller)
with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    GyroBalancerController = GyroBalancerController_[None]
