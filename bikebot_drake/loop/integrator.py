"""Integrator settings as plain data, applied with Drake's ApplySimulatorConfig."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

#: Integration schemes accepted (Drake's GetIntegrationSchemes() names the rest).
SCHEMES = ("runge_kutta2", "runge_kutta3", "runge_kutta5", "radau3", "implicit_euler", "bogacki_shampine3")
#: Schemes Drake integrates with fixed steps only: RungeKutta2Integrator has no
#: error estimate, so ApplySimulatorConfig drops use_error_control and accuracy.
FIXED_STEP_SCHEMES = ("runge_kutta2",)


@dataclass(frozen=True)
class IntegratorConfig:
    """How a run integrates the plant between controller samples.

    Args:
        scheme: one of :data:`SCHEMES` (Drake's names).
        accuracy: target accuracy of the error-controlled integrator (> 0).
        max_step_size: s; None takes the controller period (a sampled loop
            changes its held actuation every period) or 0.1 s without one.
        use_error_control: False gives fixed steps of max_step_size. Drake's
            runge_kutta2 (:data:`FIXED_STEP_SCHEMES`) has no error estimate
            and always takes fixed steps; :meth:`simulator_config` warns, in
            one line, when such a scheme is asked for error control.
    """

    scheme: str = "runge_kutta3"
    accuracy: float = 1e-6
    max_step_size: float | None = None
    use_error_control: bool = True

    def __post_init__(self):
        if self.scheme not in SCHEMES:
            raise ValueError(f"IntegratorConfig.scheme must be one of {SCHEMES}, got {self.scheme!r}")
        a = self.accuracy
        if not (isinstance(a, (int, float)) and math.isfinite(a) and 0 < a < 1):
            raise ValueError(f"IntegratorConfig.accuracy must be a number in (0, 1), got {a!r}")
        h = self.max_step_size
        if h is not None and not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise ValueError(f"IntegratorConfig.max_step_size must be None or > 0 s, got {h!r}")

    def simulator_config(self, period: float | None = None):
        """Drake's SimulatorConfig for a loop sampled every ``period`` s."""
        from pydrake.systems.analysis import SimulatorConfig

        step = self.max_step_size if self.max_step_size is not None else (period or 0.1)
        if self.use_error_control and self.scheme in FIXED_STEP_SCHEMES:
            warnings.warn(
                f"IntegratorConfig.scheme = {self.scheme!r} has no error estimate in Drake, so "
                f"accuracy = {self.accuracy:g} is not honoured: it takes fixed steps of {step:g} s "
                "(max_step_size); set use_error_control=False to say so, or choose runge_kutta3, "
                "runge_kutta5, bogacki_shampine3, radau3 or implicit_euler for error control",
                UserWarning,
                stacklevel=2,
            )
        return SimulatorConfig(
            integration_scheme=self.scheme,
            max_step_size=step,
            accuracy=self.accuracy,
            use_error_control=self.use_error_control,
            target_realtime_rate=0.0,
            publish_every_time_step=False,
        )
