"""SwitchSupervisor: the stationary/moving switch of Sec. 3.4."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from bikebot_drake.plant.bikebot import STATE_NAMES

#: Modes, as the values of the "mode" output.
STATIONARY, MOVING, TRANSITION = 0, 1, 2
MODE_NAMES = {STATIONARY: "stationary", MOVING: "moving", TRANSITION: "transition"}


@dataclass(frozen=True)
class SwitchConfig:
    """Hysteresis of the switch (Sec. 3.4, 4.2).

    Args:
        v1: m/s, stationary -> moving when the speed rises above it (> 0).
        v2: m/s, moving -> transition when the speed falls below it (> 0).
        transition: s, time after a switch back during which the steering
            is brought to zero before the stationary mode (>= 0).
    """

    v1: float = 1.2
    v2: float = 1.9
    transition: float = 5.0

    def __post_init__(self):
        for name in ("v1", "v2"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"SwitchConfig.{name} must be a finite number > 0 m/s, got {v!r}")
        t = self.transition
        if not (isinstance(t, (int, float)) and math.isfinite(t) and t >= 0):
            raise ValueError(f"SwitchConfig.transition must be a finite number >= 0 s, got {t!r}")


def next_mode(
    mode: int, speed: float, time_in_mode: float, armed: bool, cfg: SwitchConfig
) -> tuple[int, bool]:
    """The switching rule, as a pure function: returns (mode, armed).

    stationary -> moving when speed > v1*. moving -> transition when the
    speed falls below v2*, once the switch back is armed: it arms when the
    speed has exceeded v2* during the moving phase. (The paper's v1* =
    1.2 m/s is below its v2* = 1.9 m/s, so a plain threshold on v2* would
    send the bike back to the gyro at once after every start; Fig. 11 shows
    one switch each way.) transition -> stationary after ``cfg.transition``
    s, or back to moving if the speed rises above both thresholds again.
    Whatever the arming, moving -> transition when the speed falls below
    v1*.
    """
    if mode == STATIONARY:
        return (MOVING, speed > cfg.v2) if speed > cfg.v1 else (STATIONARY, False)
    if mode == MOVING:
        armed = armed or speed > cfg.v2
        # below v1* the steering balance is not trusted, armed or not
        if (armed and speed < cfg.v2) or speed < cfg.v1:
            return TRANSITION, False
        return MOVING, armed
    if speed > max(cfg.v1, cfg.v2):
        return MOVING, True
    return (STATIONARY, False) if time_in_mode >= cfg.transition else (TRANSITION, False)


class SwitchSupervisor(LeafSystem):
    """Chooses between the gyro's stationary balance and the EIC's steering
    balance by speed, with hysteresis (float only: the mode logic is not
    differentiable).

    Input port "state": BikebotPlant's state (or its measurement).
    Output port "mode": [mode, time the mode was entered (s), armed], mode
        one of STATIONARY (0), MOVING (1), TRANSITION (2); armed is 1.0 once
        the switch back may fire (see :func:`next_mode`).

    Sampled every ``period`` s. Each switch is recorded in :attr:`switches`
    (dicts with time_s, from, to, speed_mps and the state at that instant)
    during a simulation; :meth:`reset_log` clears it.

    Args:
        config: SwitchConfig (v1*, v2*, transition time).
        period: s.
        initial_mode: mode at t = 0.
    """

    def __init__(
        self, config: SwitchConfig | None = None, period: float = 0.01, initial_mode: int = STATIONARY
    ):
        super().__init__()
        self.config = SwitchConfig() if config is None else config
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"SwitchSupervisor.period must be > 0 s, got {period!r}")
        if initial_mode not in MODE_NAMES:
            raise ValueError(
                f"SwitchSupervisor.initial_mode must be one of {sorted(MODE_NAMES)}, got {initial_mode!r}"
            )
        self.period = period
        self._in = self.DeclareVectorInputPort("state", len(STATE_NAMES))
        self._xd = self.DeclareDiscreteState(BasicVector(np.array([float(initial_mode), 0.0, 0.0])))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("mode", self._xd)
        self.switches: list[dict] = []

    def reset_log(self):
        self.switches = []

    def _update(self, context, discrete_state):
        mode, since, armed = context.get_discrete_state(self._xd).value()
        x = self._in.Eval(context)
        t = context.get_time()
        new, armed = next_mode(int(mode), float(x[3]), t - since, bool(armed), self.config)
        if new != int(mode):
            self.switches.append(
                {
                    "time_s": t,
                    "from": MODE_NAMES[int(mode)],
                    "to": MODE_NAMES[new],
                    "speed_mps": float(x[3]),
                    "state": dict(zip(STATE_NAMES, map(float, x), strict=True)),
                }
            )
            discrete_state.set_value(self._xd, [float(new), t, float(armed)])
        else:
            discrete_state.set_value(self._xd, [mode, since, float(armed)])
