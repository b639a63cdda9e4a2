"""Controller C (Eq. 15) as a pure law, and its Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.common.containers import namedview

from bikebot_drake._math import where
from bikebot_drake.controllers.eic_laws import (
    DIAGNOSTIC_NAMES,
    V_MIN,
    EicGains,
    _value,
    eic_control,
)
from bikebot_drake.controllers.law import Law, SampledLaw, check_period
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, STATE_NAMES
from bikebot_drake.trajectories.source import REFERENCE_NAMES

EicDiagnostics = namedview("EicDiagnostics", DIAGNOSTIC_NAMES)

#: Control period of the paper's experiments (Sec. 4.1), s.
PAPER_PERIOD = 0.01
LOW_SPEED_MODES = ("raise", "idle")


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
    memory_names = ("roll_e_guess", "warm")

    def __init__(self, params=None, gains=None, v_min=V_MIN, on_low_speed="raise"):
        self.params = BikebotParams() if params is None else params
        self.gains = EicGains() if gains is None else gains
        if not (isinstance(v_min, (int, float)) and np.isfinite(v_min) and v_min > 0):
            raise ValueError(f"EicController.v_min must be > 0 m/s, got {v_min!r}")
        if on_low_speed not in LOW_SPEED_MODES:
            raise ValueError(f"EicController.on_low_speed must be 'raise' or 'idle', got {on_low_speed!r}")
        self.v_min, self.on_low_speed = v_min, on_low_speed

    def __call__(self, time, inputs, memory):
        x, ref = inputs["state"], inputs["reference"]
        t = float(_value(time))
        speed = x[3]
        warm = _value(memory[1]) > 0.5
        guess = memory[0] if np.all(warm) else None  # the first sample has no warm start
        zero = 0 * speed
        if self.on_low_speed == "idle":
            slow = _value(speed) < self.v_min
            if np.all(slow):  # nothing to compute: every element idles
                u = np.array([zero] * len(ACTUATION_NAMES))
                d = np.array([zero] * len(DIAGNOSTIC_NAMES))
                return {"actuation": u, "diagnostics": d}, np.asarray(memory)
            # The idle elements are evaluated at v_min (finite) and masked out.
            x = np.array([where(slow, self.v_min + zero, s) if i == 3 else s for i, s in enumerate(x)])
        else:
            slow = np.zeros(np.shape(_value(speed)), bool)
        u, diag = eic_control(self.params, self.gains, x, ref, guess=guess, time=t, v_min=self.v_min)
        d = np.array([diag[k] for k in DIAGNOSTIC_NAMES])
        u = np.array([where(slow, zero, ui) for ui in u])
        d = np.array([where(slow, zero, di) for di in d])
        roll_e = diag["roll_e"]
        new_memory = np.array(
            [where(slow, memory[0] + zero, roll_e), where(slow, memory[1] + zero, 1.0 + zero)]
        )
        return {"actuation": u, "diagnostics": d}, new_memory


def EicController(params=None, gains=None, period=PAPER_PERIOD, v_min=V_MIN, on_low_speed="raise"):
    """Controller C as a Drake system: a :class:`SampledLaw` of :class:`EicLaw`.

    Input ports "state" and "reference"; output ports "actuation" and
    "diagnostics" (see :class:`EicLaw`). ``period`` in s (default 0.01, the
    paper's 100 Hz: sampled and held); ``None`` gives the continuous-time
    controller (direct feedthrough), used for linearization. Converts to
    AutoDiffXd.

    Raises (during simulation):
        LowSpeedError, BemInfeasibleError, NonFiniteInputError (see
        eic_laws), with the time.
    """
    check_period("EicController", period)
    return SampledLaw(EicLaw(params, gains, v_min, on_low_speed), period)
