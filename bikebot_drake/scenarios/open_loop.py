"""Open-loop runs of BikebotPlant: the bike released at a small roll with no
actuation falls, as an inverted pendulum must.

At standstill with zero steering and a still flywheel pivot, Eq. (12)
reduces to J_t phi_b'' = m_b g h_b sin(phi_b): an inverted pendulum whose
linearization has the roll eigenvalues +-lambda, lambda = sqrt(m_b g h_b /
J_t) (3.70 rad/s for Table 1). Released at phi_0 from rest, the small-angle
solution is phi_0 cosh(lambda t); the nonlinear one (sin phi_b < phi_b)
reaches the fall angle a little later. This scenario shows both.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bikebot_drake import config as config_io
from bikebot_drake.loop.integrator import IntegratorConfig
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import STATE_NAMES
from bikebot_drake.plant import equations as eq


@dataclass(frozen=True)
class OpenLoopConfig(config_io.Record):
    """An open-loop run.

    Args:
        roll0: initial roll, rad (default 1 deg).
        speed0: initial speed, m/s (default 0: standstill).
        steer0: initial steering angle, rad.
        actuation: constant (jerk m/s^3, steer_rate rad/s, pivot_rate rad/s).
        duration: s, > 0; the run also ends when |roll| passes params.roll_fall.
        params: physical parameters.
        log_period: s, sampling of the logged state.
        integrator: IntegratorConfig (tighter than the closed loops' by
            default: the fall time is compared with its prediction).
    """

    roll0: float = math.radians(1.0)
    speed0: float = 0.0
    steer0: float = 0.0
    actuation: tuple = (0.0, 0.0, 0.0)
    duration: float = 3.0
    params: BikebotParams = field(default_factory=BikebotParams)
    log_period: float = 0.005
    integrator: IntegratorConfig = field(default_factory=lambda: IntegratorConfig(accuracy=1e-8))

    #: No controller: nothing is sampled.
    period = None

    def __post_init__(self):
        for name in ("roll0", "speed0", "steer0", "duration"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"OpenLoopConfig.{name} must be a finite number, got {v!r}")
        if self.duration <= 0:
            raise ValueError(f"OpenLoopConfig.duration must be > 0 s, got {self.duration!r}")
        if self.speed0 < 0:
            raise ValueError(f"OpenLoopConfig.speed0 must be >= 0 m/s, got {self.speed0!r}")
        if abs(self.roll0) >= self.params.roll_fall:
            raise ValueError(
                f"OpenLoopConfig.roll0 = {math.degrees(self.roll0):.1f} deg is already beyond "
                f"roll_fall = {math.degrees(self.params.roll_fall):.1f} deg"
            )
        if len(self.actuation) != 3 or not all(math.isfinite(a) for a in self.actuation):
            raise ValueError(f"OpenLoopConfig.actuation must be 3 finite numbers, got {self.actuation!r}")
        if not (math.isfinite(self.log_period) and self.log_period > 0):
            raise ValueError(f"OpenLoopConfig.log_period must be > 0 s, got {self.log_period!r}")

    @property
    def run_duration(self) -> float:
        return self.duration

    def initial_state(self) -> np.ndarray:
        x0 = np.zeros(len(STATE_NAMES))
        x0[STATE_NAMES.index("roll")] = self.roll0
        x0[STATE_NAMES.index("speed")] = self.speed0
        x0[STATE_NAMES.index("steer")] = self.steer0
        return x0

    def warnings(self) -> list[str]:
        return []

    def series_names(self) -> dict:
        return {"state": STATE_NAMES}

    def metrics(self, result, cause: str, end_time: float, wall: float) -> dict:
        return _metrics(result, cause, end_time, wall)


def roll_eigenvalue(p: BikebotParams) -> float:
    """lambda = sqrt(m_b g h_b / J_t(0)) (1/s): the unstable roll eigenvalue
    at the upright standstill, from Eq. (12) linearised."""
    return math.sqrt(p.m_b * p.g * p.h_b / eq.roll_inertia(p, 0.0))


def _metrics(result, cause: str, end_time: float, wall: float) -> dict:
    """fell (bool), fall_time_s (time |roll| passed roll_fall, or None),
    predicted_fall_time_s (linearised: acosh(roll_fall / roll0) / lambda, for
    a release from rest at standstill), roll_eigenvalue_per_s, sim_time_s,
    wall_time_s."""
    config = result.config
    p = config.params
    lam = roll_eigenvalue(p)
    predicted = None
    if config.speed0 == 0 and config.roll0 != 0 and not any(config.actuation):
        predicted = math.acosh(p.roll_fall / abs(config.roll0)) / lam
    return {
        "fell": cause == "fell",
        "end_cause": cause,
        "fall_time_s": end_time if cause == "fell" else None,
        "predicted_fall_time_s": predicted,
        "roll_eigenvalue_per_s": lam,
        "sim_time_s": end_time,
        "wall_time_s": wall,
    }


def save_open_loop(result, out_dir) -> dict:
    """Write series (npz), metrics and config (JSON) and the figure (PNG,
    PDF, SVG) to ``out_dir``; return the paths written."""
    from bikebot_drake.viz.common import save_figure
    from bikebot_drake.viz.open_loop import plot_open_loop

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"series": out / "open_loop_fall.npz", "json": out / "open_loop_fall.json"}
    np.savez(paths["series"], t=result.t, state=result.series["state"], state_names=np.array(STATE_NAMES))
    cfg = config_io.to_data(result.config)
    paths["json"].write_text(json.dumps({"config": cfg, "metrics": result.metrics}, indent=2) + "\n")
    for path in save_figure(plot_open_loop(result), out / "open_loop_fall"):
        paths[path.suffix[1:]] = path
    return paths
