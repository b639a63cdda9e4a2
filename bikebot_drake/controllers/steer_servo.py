"""The servoed motors between the paper's laws and the Whipple bicycle.

The paper's laws command rates (Remark 1: the actuators are servoed DC
motors): a steering rate, a rear-wheel jerk and a pivot rate. The riderless
plant takes them as its kinematic inputs; the Whipple bicycle
(:mod:`bikebot_drake.plant.whipple`) is driven by torques. This law is the
motors' servo loops, the one place the two meet:

- steer: the commanded rate is integrated to a commanded angle delta_c
  (stopped at +-steer_max, as the riderless plant's steering), and a PD
  position servo with feed-forward of the rate gives the steer torque
      tau_s = J_s (omega_b^2 (delta_c - delta) + 2 zeta omega_b (delta_c' - delta')),
  clipped at +-torque_max; J_s is the bicycle's upright steer inertia
  (Meijaard's M_deltadelta), so the loop's bandwidth is omega_b (rad/s)
  against that inertia.
- rear drive: the commanded jerk is integrated to a commanded acceleration
  a_c and speed v_c; the hub torque is feed-forward plus a speed loop,
      tau_r = m_d r_R (a_c + omega_v (v_c - v)),
  with m_d :meth:`WhippleModel.drive_mass`, clipped at +-rear_torque_max.
- pivot: the rate passes through (the Whipple model's pivot is kinematic,
  as the riderless plant's).

It also writes what the laws measure: the Whipple state mapped by
:meth:`WhippleModel.measured`, its accel the commanded a_c (the riderless
plant's accel is the integral of the commanded jerk in the same way).
"""

from __future__ import annotations

import dataclasses
import math
import types
from dataclasses import dataclass

import numpy as np
from pydrake.common.containers import namedview

from bikebot_drake import _compile
from bikebot_drake._math import clip_symmetric, stack
from bikebot_drake._templates import quick_scope_lookup
from bikebot_drake.controllers.law import Law, law_system
from bikebot_drake.params import check_positive
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, STATE_NAMES, BikebotActuation
from bikebot_drake.plant.whipple import ACTUATION_NAMES as WHIPPLE_ACTUATION_NAMES
from bikebot_drake.plant.whipple import STATE_NAMES as WHIPPLE_STATE_NAMES
from bikebot_drake.plant.whipple import WhippleModel, reduced_mass_forcing

#: The servo loops' memory (continuous states), in order: rad, m/s, m/s^2.
SERVO_MEMORY_NAMES = ("steer_cmd", "speed_cmd", "accel_cmd")
SERVO_MEMORY_UNITS = ("rad", "m/s", "m/s^2")
#: Diagnostics of the servo law, in order.
SERVO_DIAGNOSTIC_NAMES = (
    "steer_cmd",  # delta_c, rad
    "steer_servo_error",  # delta_c - delta, rad
    "steer_torque_demand",  # tau_s before the limit, N m
    "steer_torque_saturated",  # 1 while |demand| > torque_max
    "speed_cmd",  # v_c, m/s
    "rear_torque_demand",  # tau_r before the limit, N m
)
ServoMemory = namedview("ServoMemory", SERVO_MEMORY_NAMES)
WhippleState = namedview("WhippleState", WHIPPLE_STATE_NAMES)


@dataclass(frozen=True)
class ServoConfig:
    """The motors' servo loops (defaults argued in docs/whipple.md).

    Args:
        bandwidth: rad/s, omega_b of the steer position servo (40: three
            times the 13.4 rad/s natural frequency of the EIC's roll-error
            loop with a0 = 180, a1 = 25, and well below the 314 rad/s
            Nyquist rate of the 100 Hz controller).
        damping: zeta of the steer servo (1: critically damped).
        torque_max: N m, steer motor torque limit (20: a 120 W motor at
            the 6 rad/s steering-rate limit of Table 1).
        drive_bandwidth: rad/s, omega_v of the hub motor's speed loop
            (5: faster than the 3 rad/s-scale poles of the EIC's external
            law, b0 = 3, b1 = 6, b2 = 10).
        rear_torque_max: N m, hub motor torque limit (60: 1.1 m/s^2 for
            the 51 kg bikebot on 0.33 m wheels, above the references'
            accelerations).
    """

    bandwidth: float = 40.0
    damping: float = 1.0
    torque_max: float = 20.0
    drive_bandwidth: float = 5.0
    rear_torque_max: float = 60.0

    def __post_init__(self):
        check_positive(self, ("bandwidth", "damping", "torque_max", "drive_bandwidth", "rear_torque_max"))


def steer_servo_torque(inertia, bandwidth, damping, steer_cmd, steer_rate_cmd, steer, steer_rate):
    """N m: the steer servo's PD law with rate feed-forward, before the limit
    (inertia kg m^2, bandwidth rad/s, angles rad, rates rad/s)."""
    return inertia * (
        bandwidth**2 * (steer_cmd - steer) + 2.0 * damping * bandwidth * (steer_rate_cmd - steer_rate)
    )


def drive_torque(drive_mass, wheel_radius, bandwidth, accel_cmd, speed_cmd, speed):
    """N m: the hub motor's feed-forward plus speed loop, before the limit
    (kg, m, rad/s, m/s^2, m/s, m/s)."""
    return drive_mass * wheel_radius * (accel_cmd + bandwidth * (speed_cmd - speed))


class WhippleServoLaw(Law):
    """The steer servo, the rear drive and the measurement map, as a pure law
    with continuous memory (run it with ``period=None``).

    Inputs: "command" (the paper laws' actuation: jerk m/s^3, steer_rate
    rad/s, pivot_rate rad/s), "state" (the Whipple state). Outputs:
    "actuation" (rear_torque N m, steer_torque N m, pivot_rate rad/s),
    "measured_state" (:data:`bikebot_drake.plant.bikebot.STATE_NAMES`, what
    the laws read) and "diagnostics" (:data:`SERVO_DIAGNOSTIC_NAMES`).
    Memory (continuous): :data:`SERVO_MEMORY_NAMES`.

    Args:
        model: the WhippleModel being driven (its steer inertia and drive
            mass scale the loops).
        servo: ServoConfig.
        steer_max: rad, where the commanded angle stops (the riderless
            plant's steering stop).
        initial_memory: (steer_cmd rad, speed_cmd m/s, accel_cmd m/s^2) at
            t = 0; zeros if None.
    """

    name = "servo"
    inputs = {"command": ACTUATION_NAMES, "state": WHIPPLE_STATE_NAMES}
    outputs = {
        "actuation": WHIPPLE_ACTUATION_NAMES,
        "measured_state": STATE_NAMES,
        "diagnostics": SERVO_DIAGNOSTIC_NAMES,
    }
    memory_names = SERVO_MEMORY_NAMES
    continuous_memory = True

    def __init__(
        self, model: WhippleModel, servo: ServoConfig | None = None, steer_max=None, initial_memory=None
    ):
        if not isinstance(model, WhippleModel):
            raise TypeError(f"WhippleServo(model) needs a WhippleModel, got {type(model).__name__}")
        self.model = model
        self.servo = ServoConfig() if servo is None else servo
        if not isinstance(self.servo, ServoConfig):
            raise TypeError(f"WhippleServo(servo) needs a ServoConfig, got {type(servo).__name__}")
        self.steer_max = math.radians(40.0) if steer_max is None else float(steer_max)
        if not (math.isfinite(self.steer_max) and 0 < self.steer_max < math.pi / 2):
            raise ValueError(f"WhippleServo.steer_max must lie in (0, pi/2) rad, got {steer_max!r}")
        m0 = np.zeros(3) if initial_memory is None else np.asarray(initial_memory, float).reshape(-1)
        if m0.shape != (3,) or not np.all(np.isfinite(m0)):
            raise ValueError(f"WhippleServo.initial_memory must be 3 finite numbers, got {initial_memory!r}")
        self._m0 = m0
        self.steer_inertia = steer_inertia(model)
        self.drive_mass = model.drive_mass()
        self._fast = None  # {"call", "rate"}: compiled (fn, values, out), on the first float call

    def __getstate__(self):
        return {**self.__dict__, "_fast": None}  # compiled functions stay in their process

    def _compiled(self):
        """The float path: :meth:`_call_generic` and :meth:`_memory_rate_generic`
        traced and compiled (parameters as arguments), or False when
        BIKEBOT_COMPILE=off."""
        if self._fast is None:
            self._fast = False
            if _compile.enabled():
                fns, names = _compiled_servo(_compile.backend())
                values = np.array([_parameter_values(self)[n] for n in names], float)
                self._fast = {
                    what: (fn, values, np.empty(n))
                    for what, (fn, n) in zip(("call", "rate"), fns, strict=True)
                }
        return self._fast

    def _float_inputs(self, inputs, memory):
        cmd, state = inputs["command"], inputs["state"]
        if all(type(a) is np.ndarray and a.dtype == float for a in (cmd, state, memory)):
            return cmd, state, memory
        return None

    def initial_memory(self) -> np.ndarray:
        return self._m0.copy()

    def _steer_rate_cmd(self, inputs, memory):
        cmd = BikebotActuation(inputs["command"])
        return eq.stopped_rate(ServoMemory(memory).steer_cmd, cmd.steer_rate, self.steer_max)

    def __call__(self, time, inputs, memory):
        arrays = self._float_inputs(inputs, memory)
        fast = arrays is not None and self._compiled()
        if fast:
            fn, values, out = fast["call"]
            try:
                if fn(*arrays, values, out) == 1.0:
                    out = out.copy()
                    return {
                        "actuation": out[:3],
                        "measured_state": out[3 : 3 + len(STATE_NAMES)],
                        "diagnostics": out[3 + len(STATE_NAMES) :],
                    }, memory
            except _compile.CompiledDomainError:
                pass  # the generic path gives numpy's inf/NaN
        return self._call_generic(time, inputs, memory)

    def _call_generic(self, time, inputs, memory):
        s, m, cmd = WhippleState(inputs["state"]), ServoMemory(memory), BikebotActuation(inputs["command"])
        sv = self.servo
        rate_cmd = self._steer_rate_cmd(inputs, memory)
        tau_s = steer_servo_torque(
            self.steer_inertia, sv.bandwidth, sv.damping, m.steer_cmd, rate_cmd, s.steer, s.steer_rate
        )
        measured = self.model.measured(inputs["state"], m.accel_cmd)
        speed = measured[STATE_NAMES.index("speed")]
        tau_r = drive_torque(
            self.drive_mass, self.model.k["rR"], sv.drive_bandwidth, m.accel_cmd, m.speed_cmd, speed
        )
        actuation = stack(
            [
                clip_symmetric(tau_r, sv.rear_torque_max),
                clip_symmetric(tau_s, sv.torque_max),
                cmd.pivot_rate + 0 * tau_s,
            ]
        )
        saturated = eq.at_stop(tau_s, sv.torque_max)
        diagnostics = stack(
            [m.steer_cmd + 0 * tau_s, m.steer_cmd - s.steer, tau_s, saturated, m.speed_cmd + 0 * tau_s, tau_r]
        )
        return {"actuation": actuation, "measured_state": measured, "diagnostics": diagnostics}, memory

    def memory_rate(self, time, inputs, memory, outputs):
        arrays = self._float_inputs(inputs, memory)
        fast = arrays is not None and self._compiled()
        if fast:
            fn, values, out = fast["rate"]
            try:
                if fn(*arrays, values, out) == 1.0:
                    return out.copy()
            except _compile.CompiledDomainError:
                pass
        return self._memory_rate_generic(time, inputs, memory, outputs)

    def _memory_rate_generic(self, time, inputs, memory, outputs):
        m, cmd = ServoMemory(memory), BikebotActuation(inputs["command"])
        rate_cmd = self._steer_rate_cmd(inputs, memory)
        return stack([rate_cmd, m.accel_cmd + 0 * rate_cmd, cmd.jerk + 0 * rate_cmd])


_SERVO_SCALARS = ("steer_inertia", "drive_mass", "steer_max")


def _parameter_values(law: WhippleServoLaw) -> dict:
    """The float parameters the servo law reads, by name: the ServoConfig's
    fields, its scalars and the model's geometric parameters ("k.<name>")."""
    values = {f"servo.{n}": getattr(law.servo, n) for n in _float_fields(law.servo)}
    values.update({n: getattr(law, n) for n in _SERVO_SCALARS})
    values.update({f"k.{n}": v for n, v in law.model.k.items()})
    return values


def _float_fields(record) -> list[str]:
    return [f.name for f in dataclasses.fields(record) if isinstance(getattr(record, f.name), float)]


_COMPILED: dict = {}


def _compiled_servo(backend: str):
    """((call fn, its output count), (rate fn, 3)), parameter names: the
    generic :meth:`WhippleServoLaw._call_generic` (actuation, measured
    state, diagnostics, flat) and ``_memory_rate_generic`` traced on a law
    whose parameters are traced inputs; f(command, state, memory, p, out)."""
    if backend not in _COMPILED:
        from bikebot_drake.plant.whipple import benchmark

        tape = _compile.Tape()
        template = WhippleServoLaw.__new__(WhippleServoLaw)
        template.servo, template.model = ServoConfig(), WhippleModel(benchmark())
        template.steer_inertia = template.drive_mass = template.steer_max = 1.0
        names = list(_parameter_values(template))
        p = dict(zip(names, tape.inputs("p", len(names)), strict=True))
        tracer = WhippleServoLaw.__new__(WhippleServoLaw)
        tracer.servo = types.SimpleNamespace(**{n[6:]: v for n, v in p.items() if n.startswith("servo.")})
        for n in _SERVO_SCALARS:
            setattr(tracer, n, p[n])
        tracer.model = WhippleModel.__new__(WhippleModel)
        tracer.model.k = {n[2:]: v for n, v in p.items() if n.startswith("k.")}
        inputs = {
            "command": tape.inputs("command", 3),
            "state": tape.inputs("state", len(WHIPPLE_STATE_NAMES)),
        }
        memory = tape.inputs("memory", len(SERVO_MEMORY_NAMES))
        outputs, _ = tracer._call_generic(0.0, inputs, memory)
        flat = [*outputs["actuation"], *outputs["measured_state"], *outputs["diagnostics"]]
        rate = tracer._memory_rate_generic(0.0, inputs, memory, None)
        args, checked = ["command", "state", "memory", "p"], range(3)
        call = _compile.compile_traced("WhippleServoLaw_call", tape, args, flat, checked, into=True)
        rate = _compile.compile_traced("WhippleServoLaw_rate", tape, args, list(rate), checked, into=True)
        _COMPILED[backend] = ((call, len(flat)), (rate, len(SERVO_MEMORY_NAMES))), names
    return _COMPILED[backend]


def steer_inertia(model: WhippleModel) -> float:
    """kg m^2: the upright steer inertia M_deltadelta of Meijaard's linear
    model (the reduced mass matrix's steer entry at upright rest)."""
    x0 = model.upright_state(0.0)
    q, u = model._speeds(x0)
    S, _ = reduced_mass_forcing(model.k, q, u, {"rear_torque": 0, "steer_torque": 0, "pivot_rate": 0})
    return float(S[2][2])


def _whipple_servo(model, servo=None, steer_max=None, initial_memory=None):
    """The motors' servo loops as a Drake system: :class:`WhippleServoLaw` in
    a continuous :class:`SampledLaw_` (its memory a continuous state; direct
    feedthrough from "command" and "state" to the outputs).

    Input ports "command", "state"; output ports "actuation",
    "measured_state", "diagnostics" (see :class:`WhippleServoLaw`).
    """
    return WhippleServoLaw(model, servo, steer_max, initial_memory), None, 0.0


WhippleServo_ = law_system("WhippleServo_", _whipple_servo)
with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    WhippleServo = WhippleServo_[None]
