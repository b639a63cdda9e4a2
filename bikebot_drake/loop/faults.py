"""Faults of the riderless closed loop, as data: what ``build_diagram(config,
faults=...)`` puts in the diagram. Each fault is a Drake system in the
diagram or a parameter of one, never a patch inside a controller.

- ``delay``: s, an actuation delay, a DiscreteTimeDelay between the
  controllers and the plant (whole controller periods).
- ``mismatch_param`` / ``mismatch_scale``: model mismatch, the
  controllers are built with ``params.<name> * scale`` while the plant keeps
  the true value.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from bikebot_drake.params import BikebotParams

#: Parameters a model-mismatch campaign may scale (the issue's list).
MISMATCH_PARAMS = ("m_b", "h_b", "J_b", "l", "l_t", "I_z", "omega_s")


@dataclass(frozen=True)
class Faults:
    """Faults of one run (the defaults: none).

    Args:
        delay: s, actuation delay (>= 0; a multiple of the controller period).
        mismatch_param: "" or one of :data:`MISMATCH_PARAMS`.
        mismatch_scale: the controllers' value of it over the plant's (> 0).
    """

    delay: float = 0.0
    mismatch_param: str = ""
    mismatch_scale: float = 1.0

    def __post_init__(self):
        if not (math.isfinite(self.delay) and self.delay >= 0):
            raise ValueError(f"Faults.delay must be >= 0 s, got {self.delay!r}")
        if self.mismatch_param not in ("", *MISMATCH_PARAMS):
            raise ValueError(
                f"Faults.mismatch_param must be one of {MISMATCH_PARAMS}, got {self.mismatch_param!r}"
            )
        if not (math.isfinite(self.mismatch_scale) and self.mismatch_scale > 0):
            raise ValueError(f"Faults.mismatch_scale must be > 0, got {self.mismatch_scale!r}")

    def controller_params(self, p: BikebotParams) -> BikebotParams:
        """The parameters the controllers are built with."""
        if not self.mismatch_param:
            return p
        return dataclasses.replace(
            p, **{self.mismatch_param: getattr(p, self.mismatch_param) * self.mismatch_scale}
        )

    def delay_steps(self, period: float | None) -> int:
        """The delay in controller periods (raises ValueError when it is not whole)."""
        if self.delay == 0:
            return 0
        if period is None:
            raise ValueError("an actuation delay needs a sampled controller (config.period)")
        n = round(self.delay / period)
        if abs(n * period - self.delay) > 1e-9:
            raise ValueError(f"Faults.delay = {self.delay:g} s is not a multiple of the period {period:g} s")
        return n
