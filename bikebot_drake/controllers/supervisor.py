"""SwitchSupervisor: the stationary/moving switch of Sec. 3.4."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.containers import namedview

from bikebot_drake._math import where
from bikebot_drake._templates import quick_scope_lookup
from bikebot_drake.controllers.law import Law, check_period, is_float_vector, law_system
from bikebot_drake.controllers.supervisor_compiled import compiled_supervisor
from bikebot_drake.plant.bikebot import STATE_NAMES, BikebotState

#: Modes, as the values of the "mode" output.
STATIONARY, MOVING, TRANSITION = 0, 1, 2
MODE_NAMES = {STATIONARY: "stationary", MOVING: "moving", TRANSITION: "transition"}
#: The supervisor's "mode" vector.
MODE_VECTOR_NAMES = ("mode", "since", "armed")
ModeVector = namedview("ModeVector", MODE_VECTOR_NAMES)


@dataclass(frozen=True)
class SwitchConfig:
    """Hysteresis of the switch (Sec. 3.4, 4.2).

    Args:
        v1: m/s, stationary -> moving when the speed rises above it (> 0).
        v2: m/s, moving -> transition when the speed falls below it (> 0).
        transition: s, time after a switch back during which the steering
            is brought to zero before the stationary mode (>= 0).
        band: m/s (>= 0), hysteresis against a noisy speed: the switch back
            arms only once the speed exceeds v2* + band, the transition
            resumes moving only above max(v1*, v2*) + band, and an unarmed
            moving bike falls back only below v1* - band. The
            default 0.05 m/s is five sigmas of the paper-like speed noise
            (SensorConfig.speed_sigma = 0.01 m/s), so a speed held within
            the band around v2* does not chatter; 0 is the paper's single
            threshold.
        transition_steer: how the transition brings the steering to zero:
            "return" at the stationary mode's rate,
            -STEER_RETURN_RATE phi (2 1/s), or "ramp" (default), linearly over the
            ``transition`` time. With noisy sensors the steering at the
            switch back is not zero (0.6 deg on seed 0) and the ramp keeps
            it while the bike still moves; the pivot integrates the turn's
            roll torque to its stop (docs/gyro.md, "Sensor noise and the
            stationary gyro").
    """

    v1: float = 1.2
    v2: float = 1.9
    transition: float = 5.0
    band: float = 0.05
    transition_steer: str = "ramp"

    def __post_init__(self):
        for name in ("v1", "v2"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"SwitchConfig.{name} must be a finite number > 0 m/s, got {v!r}")
        t = self.transition
        if not (isinstance(t, (int, float)) and math.isfinite(t) and t >= 0):
            raise ValueError(f"SwitchConfig.transition must be a finite number >= 0 s, got {t!r}")
        if self.transition_steer not in ("return", "ramp"):
            raise ValueError(
                f"SwitchConfig.transition_steer must be 'return' or 'ramp', got {self.transition_steer!r}"
            )
        b = self.band
        if not (isinstance(b, (int, float)) and math.isfinite(b) and b >= 0):
            raise ValueError(f"SwitchConfig.band must be a finite number >= 0 m/s, got {b!r}")


def next_mode(mode, speed, time_in_mode, armed, cfg: SwitchConfig):
    """The switching rule, as a pure, branch-free function: returns (mode, armed),
    elementwise over batches.

    stationary -> moving when speed > v1*. moving -> transition when the
    speed falls below v2*, once the switch back is armed: it arms when the
    speed has exceeded v2* during the moving phase. (The paper's v1* =
    1.2 m/s is below its v2* = 1.9 m/s, so a plain threshold on v2* would
    send the bike back to the gyro at once after every start; Fig. 11 shows
    one switch each way.) transition -> stationary after ``cfg.transition``
    s, or back to moving if the speed rises above both thresholds again.
    Whatever the arming, moving -> transition when the speed falls below
    v1*.

    Hysteresis (``cfg.band``): arming needs speed > v2* + band and resuming
    needs speed > max(v1*, v2*) + band, while the armed moving -> transition
    still fires below v2*. A switch back followed by a resume thus needs the
    speed to cross a band of width ``band``, which noise of a few hundredths
    of m/s around v2* does not. The armed switch-back threshold itself is
    not moved: the band above v2* already separates it from the arming and
    resume thresholds, and v2* keeps the paper's meaning (where the gyro
    takes over on the way down). The unarmed fallback below v1* has the
    same problem at the start (stationary -> moving above v1*, straight
    back below it on the next noisy sample), so it fires below v1* - band.
    """
    mode, speed, armed = np.round(np.asarray(mode, float)), np.asarray(speed, float), np.asarray(armed, bool)
    new_mode, new_armed = switch_rule(mode, speed, time_in_mode, armed, cfg)
    return np.asarray(new_mode).astype(int)[()], np.asarray(new_armed, bool)[()]


def switch_rule(mode, speed, time_in_mode, armed, cfg: SwitchConfig):
    """The rule of :func:`next_mode` on a rounded ``mode`` and a boolean
    ``armed``, written with :func:`~bikebot_drake._math.where` only, so the
    same source runs on numpy (scalars and batches) and on the compiled
    path's traced values (:mod:`.supervisor_compiled`). Returns (mode,
    armed) as selections: ints and bools on numpy, traced values there.
    ``a & b`` is ``where(a, b, False)``, ``a | b`` is ``where(a, True, b)``."""
    # stationary
    start = speed > cfg.v1
    arm = speed > cfg.v2 + cfg.band
    st_mode, st_armed = where(start, MOVING, STATIONARY), where(start, arm, False)
    # moving: below v1* the steering balance is not trusted, armed or not
    mv_armed = where(armed, True, arm)
    back = where(where(mv_armed, speed < cfg.v2, False), True, speed < cfg.v1 - cfg.band)
    mv_mode, mv_armed = where(back, TRANSITION, MOVING), where(back, False, mv_armed)
    # transition
    resume = speed > max(cfg.v1, cfg.v2) + cfg.band
    tr_mode = where(resume, MOVING, where(time_in_mode >= cfg.transition, STATIONARY, TRANSITION))
    is_st, is_mv = mode == STATIONARY, mode == MOVING
    new_mode = where(is_st, st_mode, where(is_mv, mv_mode, tr_mode))
    new_armed = where(is_st, st_armed, where(is_mv, mv_armed, resume))
    return new_mode, new_armed


class SupervisorLaw(Law):
    """The switch of Sec. 3.4 as a pure law (float only: the mode logic is
    not differentiable).

    Input "state" (the plant's state or its measurement). Output "mode":
    :data:`MODE_VECTOR_NAMES` = (mode, since, armed): the mode, one of
    STATIONARY (0), MOVING (1), TRANSITION (2); the time it was entered (s);
    1.0 once the switch back may fire (see :func:`next_mode`). Memory: the
    same three values. The switches of a run are read from its logged mode
    (``Result.metrics["switches"]``), not kept in the system.
    """

    name = "supervisor"
    inputs = {"state": STATE_NAMES}
    outputs = {"mode": MODE_VECTOR_NAMES}
    memory_names = MODE_VECTOR_NAMES
    scalar_types = (float,)

    def __init__(self, config: SwitchConfig | None = None, initial_mode: int = STATIONARY):
        self.config = SwitchConfig() if config is None else config
        if initial_mode not in MODE_NAMES:
            raise ValueError(
                f"SwitchSupervisor.initial_mode must be one of {sorted(MODE_NAMES)}, got {initial_mode!r}"
            )
        self.initial_mode = initial_mode
        self._compiled = None  # the compiled float path, built on the first float call

    def initial_memory(self) -> np.ndarray:
        return np.array([float(self.initial_mode), 0.0, 0.0])

    def step(self, time, memory, state):
        """(mode, since, armed) after one sample at ``time`` (s), from the
        memory (:data:`MODE_VECTOR_NAMES`) and the state: generic over
        floats, batches and the compiled path's traced values (armed as a
        bool selection)."""
        m = ModeVector(memory)
        mode = np.round(m.mode)
        new, armed = switch_rule(mode, BikebotState(state).speed, time - m.since, m.armed > 0.5, self.config)
        return new, where(new != mode, time, m.since), armed

    def __call__(self, time, inputs, memory):
        state = inputs["state"]
        fast = self._float_step(time, memory, state)
        if fast is None:
            new, since, armed = self.step(time, memory, state)
            speed = BikebotState(state).speed
            fast = np.array([np.asarray(new, float), since + 0 * speed, np.asarray(armed, float)])
        return {"mode": fast}, fast

    def _float_step(self, time, memory, state):
        """:meth:`step` as the memory vector on the compiled path
        (:mod:`.supervisor_compiled`) when the time is a float and the
        memory and state float vectors (a Drake float sample), or None where
        the generic path runs: compiling off, batches, non-finite inputs."""
        if not (
            type(time) in (float, np.float64)
            and is_float_vector(memory, len(MODE_VECTOR_NAMES))
            and is_float_vector(state, len(STATE_NAMES))
        ):
            return None
        if self._compiled is None:
            self._compiled = compiled_supervisor(self) or False
        if not self._compiled:
            return None
        return self._compiled(time, memory, state)

    def __getstate__(self):
        # the compiled function is a cache, rebuilt on the first float call
        return {**self.__dict__, "_compiled": None}


def _switch_supervisor(
    config: SwitchConfig | None = None, period: float = 0.01, initial_mode: int = STATIONARY
):
    """The supervisor as a Drake system: :class:`SupervisorLaw` in a
    :class:`SampledLaw_`, sampled every ``period`` s (float only: the mode
    logic is not differentiable). Input port "state"; output port "mode"
    (:data:`MODE_VECTOR_NAMES`).

    Args:
        config: SwitchConfig. period: s (> 0). initial_mode: at t = 0.
    """
    check_period("SwitchSupervisor", period, allow_none=False)
    return SupervisorLaw(config, initial_mode), period, 0.0


SwitchSupervisor_ = law_system("SwitchSupervisor_", _switch_supervisor, T_list=(float,))
with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    SwitchSupervisor = SwitchSupervisor_[None]
