"""run(config=...): one Simulator run of any scenario, one monitor, one Result.

    from bikebot_drake import SimulationConfig, run
    result = run(config=SimulationConfig(scenario="figure8", radius=6.0, speed=2.1))
    result.get("roll"), result.metrics["position_error_mean_m"]

The run ends early, with the time and the cause in ``metrics["end_cause"]``,
when the plant's model says the bike fell, when the state becomes
non-finite, when a controller fails (a typed EicError, or a law's NaN), or
when the integrator gives up. The same config (and seed) gives
bit-identical results.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import EventStatus

from bikebot_drake.controllers.eic_laws import EicError
from bikebot_drake.controllers.law import NonFiniteOutputError
from bikebot_drake.plant.model import NonFiniteError


@dataclass
class Result:
    """Named time series and metrics of one run.

    ``series[group]`` is an array (len(names[group]), len(t)) for each
    logged group ("state", "reference", "actuation", "diagnostics", ...);
    :meth:`get` fetches one signal by name, e.g. ``result.get("roll")``
    (the first group that names it, state first).
    """

    config: object
    t: np.ndarray
    series: dict
    names: dict
    metrics: dict

    def get(self, name: str) -> np.ndarray:
        for group, names in self.names.items():
            if name in names and group in self.series:
                return self.series[group][names.index(name)]
        known = [n for g in self.names.values() for n in g]
        raise KeyError(f"no series {name!r}; names are {known}")

    def position_error(self) -> np.ndarray:
        """|r_C2 - r_d| of the true state (m)."""
        ref = self.series["reference"]
        return np.hypot(self.get("x") - ref[0], self.get("y") - ref[1])

    def save(self, out_dir) -> dict:
        """series.npz and result.json (config, metrics) in ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {"series": out / "series.npz", "json": out / "result.json"}
        np.savez(paths["series"], t=self.t, **self.series)
        record = {
            "kind": type(self.config).__name__,
            "config": self.config.to_dict(),
            "metrics": self.metrics,
        }
        paths["json"].write_text(json.dumps(record, indent=2) + "\n")
        return paths

    @classmethod
    def load(cls, out_dir) -> Result:
        from bikebot_drake.loop.build import _BUILDERS

        out = Path(out_dir)
        data = json.loads((out / "result.json").read_text())
        kinds = {k.__name__: k for k in _BUILDERS}
        kind = kinds[data.get("kind", "SimulationConfig")]
        config = kind.from_dict(data["config"])
        names = config.series_names()
        with np.load(out / "series.npz") as z:
            series = {k: z[k] for k in names if k in z}
            t = z["t"]
        return cls(config, t, series, names, data["metrics"])


def run(*, config, faults=None, progress=None, observe=None) -> Result:
    """Run the scenario of ``config`` (SimulationConfig, RiderConfig or
    OpenLoopConfig) for its duration and return the :class:`Result`;
    ``faults``: :class:`bikebot_drake.loop.faults.Faults` of the diagram;
    ``progress``: called with the simulated time (s) after every step;
    ``observe``: called with the time and the plant's state after every
    step (a live view: :class:`bikebot_drake.viz.animation.LiveView`).

    Integrator: ``config.integrator`` (an IntegratorConfig) through Drake's
    ApplySimulatorConfig, its maximum step the controller period.
    """
    from bikebot_drake.loop.build import build_diagram

    diagram, h = build_diagram(config, faults)
    for problem in config.warnings():
        warnings.warn(problem, stacklevel=2)
    simulator = Simulator(diagram)
    ApplySimulatorConfig(config.integrator.simulator_config(config.period), simulator)
    context = simulator.get_mutable_context()
    plant = h["plant"]
    model = plant.model
    outcome = {"cause": "duration reached"}

    plant_context = plant.GetMyContextFromRoot(context)  # the monitor sees this root context
    succeeded = EventStatus.Succeeded()  # returned (copied by Drake) after every step

    def monitor(root_context):
        if progress is not None:
            progress(root_context.get_time())
        mine = plant_context if root_context is context else plant.GetMyContextFromRoot(root_context)
        x = mine.get_continuous_state_vector().CopyToVector()
        if observe is not None:
            observe(root_context.get_time(), x)
        if not all(map(math.isfinite, x.tolist())):  # a fifth of np.all(np.isfinite(x)) per step
            outcome["cause"] = "non-finite state"
        elif model.fallen(x):
            outcome["cause"] = "fell"
        else:
            return succeeded
        return EventStatus.ReachedTermination(diagram, outcome["cause"])

    simulator.set_monitor(monitor)
    wall = time.perf_counter()
    try:
        simulator.Initialize()
        simulator.AdvanceTo(config.run_duration)
    except (EicError, NonFiniteOutputError) as err:
        outcome["cause"] = f"controller: {err}"
    except NonFiniteError as err:
        outcome["cause"] = f"non-finite state: {err}"
    except RuntimeError as err:
        outcome["cause"] = f"integrator: {str(err).splitlines()[0]}"
    wall = time.perf_counter() - wall
    series, t = {}, None
    for name, logger in h["loggers"].items():
        log = logger.FindLog(context)
        series[name] = log.data().copy()
        t = log.sample_times().copy() if t is None else t
    n = min(len(t), *(s.shape[1] for s in series.values()))
    series = {k: v[:, :n] for k, v in series.items()}
    result = Result(config, t[:n], series, config.series_names(), {})
    result.metrics = config.metrics(result, outcome["cause"], float(context.get_time()), wall)
    return result
