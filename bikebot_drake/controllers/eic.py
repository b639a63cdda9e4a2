"""Controller C (Eq. 15) as a pure law, and its Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.common.containers import namedview

from bikebot_drake._compile import CompiledDomainError
from bikebot_drake._math import where
from bikebot_drake._templates import quick_scope_lookup
from bikebot_drake.controllers.eic_compiled import compiled_eic
from bikebot_drake.controllers.eic_laws import (
    DIAGNOSTIC_NAMES,
    V_MIN,
    EicGains,
    _value,
    eic_control,
)
from bikebot_drake.controllers.law import Law, check_period, is_float_vector, law_system
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, STATE_NAMES, BikebotState
from bikebot_drake.trajectories.source import REFERENCE_NAMES

EicDiagnostics = namedview("EicDiagnostics", DIAGNOSTIC_NAMES)
EicMemory = namedview("EicMemory", ("roll_e_guess", "warm"))

#: Control period of the paper's experiments (Sec. 4.1), s.
PAPER_PERIOD = 0.01
LOW_SPEED_MODES = ("raise", "idle")
_ROLL_E = DIAGNOSTIC_NAMES.index("roll_e")
_N_U = len(ACTUATION_NAMES)


class EicLaw(Law):
    """The EIC tracking-and-balance law C of Eq. (15), as a pure law.

    u_r = u_r^ext (Eq. 7), u_psi = u_psi^int (Eq. 14), u_w = 0, converted to
    the plant's actuation (jerk, steer_rate, pivot_rate) with the steering
    rate limited (:func:`eic_laws.eic_control`).

    Inputs: "state" (the plant's state or its measurement), "reference"
    (TrajectorySource's 10-vector). Outputs: "actuation" (jerk m/s^3,
    steer_rate rad/s, pivot_rate rad/s) and "diagnostics"
    (:data:`DIAGNOSTIC_NAMES`). Memory: ``roll_e_guess`` (rad, the last
    phi_b^e, Newton's warm start for Eq. 13) and ``warm`` (1 once a sample
    has set it). The warm start only chooses among roots of Eq. (13); it
    never changes a root's value.

    Args:
        params: BikebotParams the controller believes in.
        gains: EicGains.
        v_min: m/s; below it the external law is singular.
        on_low_speed: "raise" (LowSpeedError below v_min) or "idle" (zero
            actuation and diagnostics for the samples below v_min, for loops
            where a supervisor hands low speeds to the gyro).
    """

    name = "eic_controller"
    inputs = {"state": STATE_NAMES, "reference": REFERENCE_NAMES}
    outputs = {"actuation": ACTUATION_NAMES, "diagnostics": DIAGNOSTIC_NAMES}
    memory_names = EicMemory.get_fields()

    def __init__(self, params=None, gains=None, v_min=V_MIN, on_low_speed="raise"):
        self.params = BikebotParams() if params is None else params
        self.gains = EicGains() if gains is None else gains
        if not (isinstance(v_min, (int, float)) and np.isfinite(v_min) and v_min > 0):
            raise ValueError(f"EicController.v_min must be > 0 m/s, got {v_min!r}")
        if on_low_speed not in LOW_SPEED_MODES:
            raise ValueError(f"EicController.on_low_speed must be 'raise' or 'idle', got {on_low_speed!r}")
        self.v_min, self.on_low_speed = v_min, on_low_speed
        self._compiled = None  # the compiled float path, built on the first float call

    def __getstate__(self):
        # the compiled functions are a cache, rebuilt on the first float call
        return {**self.__dict__, "_compiled": None}

    def _float_held(self, time, x, ref, memory):
        """One float sample on the compiled path (:mod:`.eic_compiled`) as
        the tuple [guess, warm, actuation, diagnostics], or None where the
        generic path must run: compiling off, non-finite inputs, a speed
        below v_min or a domain error of the generated Python (its typed
        errors and idling live there)."""
        if self._compiled is None:
            self._compiled = compiled_eic(self.params, self.gains) or False
        if not self._compiled or not x[3] >= self.v_min:
            return None
        t = float(time)
        guess = float(memory[0]) if memory[1] > 0.5 else None
        try:
            out = self._compiled(x, ref, guess, t)
        except CompiledDomainError:
            out = None  # the generic path has numpy's inf/NaN and the typed errors
        if out is None:
            return None
        u, d = out
        return (d[_ROLL_E], 1.0, *u, *d)

    def _float_call(self, time, x, ref, memory):
        """:meth:`_float_held` as the law's outputs and memory (views of one array)."""
        held = self._float_held(time, x, ref, memory)
        if held is None:
            return None
        held = np.array(held)
        n = 2 + _N_U
        return {"actuation": held[2:n], "diagnostics": held[n:]}, held[:2]

    def held_sample(self, time, inputs, memory):
        """:meth:`Law.held_sample`: the compiled float sample, flat (the
        same floats as :meth:`__call__`'s outputs and memory)."""
        x, ref = inputs["state"], inputs["reference"]
        if is_float_vector(x, 9) and is_float_vector(ref, 10) and is_float_vector(memory, 2):
            return self._float_held(time, x, ref, memory)
        return None

    def __call__(self, time, inputs, memory):
        x, ref = inputs["state"], inputs["reference"]
        if is_float_vector(x, 9) and is_float_vector(ref, 10) and is_float_vector(memory, 2):
            fast = self._float_call(time, x, ref, memory)
            if fast is not None:
                return fast
        m = EicMemory(memory)
        t = float(_value(time))
        speed = BikebotState(x).speed
        warm = _value(m.warm) > 0.5
        guess = m.roll_e_guess if np.all(warm) else None  # the first sample has no warm start
        zero = 0 * speed
        if self.on_low_speed == "idle":
            slow = _value(speed) < self.v_min
            if np.all(slow):  # nothing to compute: every element idles
                u = np.array([zero] * len(ACTUATION_NAMES))
                d = np.array([zero] * len(DIAGNOSTIC_NAMES))
                return {"actuation": u, "diagnostics": d}, np.asarray(memory)
            # The idle elements are evaluated at v_min (finite) and masked out.
            x = np.array(x, copy=True)
            BikebotState(x).speed = where(slow, self.v_min + zero, speed)
        else:
            slow = np.zeros(np.shape(_value(speed)), bool)
        u, diag = eic_control(self.params, self.gains, x, ref, guess=guess, time=t, v_min=self.v_min)
        d = np.array([diag[k] for k in DIAGNOSTIC_NAMES])
        u = np.array([where(slow, zero, ui) for ui in u])
        d = np.array([where(slow, zero, di) for di in d])
        new = np.array(
            [where(slow, m.roll_e_guess + zero, diag["roll_e"]), where(slow, m.warm + zero, 1.0 + zero)]
        )
        return {"actuation": u, "diagnostics": d}, new


def _eic_controller(params=None, gains=None, period=PAPER_PERIOD, v_min=V_MIN, on_low_speed="raise"):
    """Controller C as a Drake system: :class:`EicLaw` in a :class:`SampledLaw_`.

    Input ports "state" and "reference"; output ports "actuation" and
    "diagnostics" (see :class:`EicLaw`). Converts to AutoDiffXd.

    Args:
        params, gains, v_min, on_low_speed: as for :class:`EicLaw`.
        period: s (default 0.01, the paper's 100 Hz: sampled and held);
            ``None`` gives the continuous-time controller (direct
            feedthrough), used for linearization.

    Raises (during simulation):
        LowSpeedError, BemInfeasibleError, NonFiniteInputError (see
        eic_laws), with the time.
    """
    check_period("EicController", period)
    return EicLaw(params, gains, v_min, on_low_speed), period, 0.0


EicController_ = law_system("EicController_", _eic_controller)
with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    EicController = EicController_[None]
