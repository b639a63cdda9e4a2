"""EicController: the EIC tracking-and-balance controller C as a Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector_, LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from bikebot_drake.controllers.eic_laws import (
    DIAGNOSTIC_NAMES,
    V_MIN,
    EicGains,
    _value,
    eic_control,
)
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, STATE_NAMES
from bikebot_drake.trajectories.source import REFERENCE_NAMES

EicDiagnostics = namedview("EicDiagnostics", DIAGNOSTIC_NAMES)

#: Control period of the paper's experiments (Sec. 4.1), s.
PAPER_PERIOD = 0.01


@TemplateSystem.define("EicController_", T_list=(float, AutoDiffXd))
def EicController_(T):
    class Impl(LeafSystem_[T]):
        """The EIC tracking-and-balance controller C of Eq. (15).

        u_r = u_r^ext (Eq. 7), u_psi = u_psi^int (Eq. 14), u_w = 0, converted
        to the plant's actuation (jerk, steer_rate, pivot_rate) with the
        steering rate limited (see :func:`eic_laws.eic_control`).

        Input ports:
            "state": BikebotPlant's state (or a sensor estimate of it).
            "reference": TrajectorySource's 10-vector (r_d and 4 derivatives).
        Output ports:
            "actuation": (jerk m/s^3, steer_rate rad/s, pivot_rate rad/s).
            "diagnostics": :data:`DIAGNOSTIC_NAMES` (phi_b^e and its two
                directional derivatives, u_psi^ext, u_psi^int, d_0 of Eq. 19,
                e_p, the saturation flag, ...).

        Args:
            params: BikebotParams the controller believes in.
            gains: EicGains.
            period: control period in s (default 0.01, the paper's 100 Hz):
                a periodic discrete update samples the inputs and holds the
                outputs (zero-order hold). ``None`` gives the continuous-time
                controller (outputs computed from the inputs whenever
                evaluated; direct feedthrough), used for linearization.
            v_min: m/s; below it the external law is singular.
            on_low_speed: "raise" (LowSpeedError below v_min, the default) or
                "idle" (zero actuation and zero diagnostics below v_min, for
                diagrams where a supervisor hands low speeds to the gyro).

        Raises (during simulation):
            LowSpeedError, BemInfeasibleError (see eic_laws), with the time.
        """

        def _construct(
            self,
            params=None,
            gains=None,
            period=PAPER_PERIOD,
            v_min=V_MIN,
            on_low_speed="raise",
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            self.params = BikebotParams() if params is None else params
            self.gains = EicGains() if gains is None else gains
            if period is not None and not (np.isfinite(period) and period > 0):
                raise ValueError(f"EicController.period must be None or > 0 s, got {period!r}")
            if not (np.isfinite(v_min) and v_min > 0):
                raise ValueError(f"EicController.v_min must be > 0 m/s, got {v_min!r}")
            if on_low_speed not in ("raise", "idle"):
                raise ValueError(
                    f"EicController.on_low_speed must be 'raise' or 'idle', got {on_low_speed!r}"
                )
            self.period, self.v_min, self.on_low_speed = period, v_min, on_low_speed
            self._state_port = self.DeclareVectorInputPort("state", len(STATE_NAMES))
            self._ref_port = self.DeclareVectorInputPort("reference", len(REFERENCE_NAMES))
            n_u, n_d = len(ACTUATION_NAMES), len(DIAGNOSTIC_NAMES)
            self._n_u, self._n_d = n_u, n_d
            if period is None:
                # One evaluation per context change feeds both outputs.
                self._cache = self.DeclareCacheEntry(
                    "eic_control",
                    ValueProducer(
                        allocate=AbstractValue.Make(BasicVector_[T](n_u + n_d)).Clone,
                        calc=self._calc_cache,
                    ),
                    {self._state_port.ticket(), self._ref_port.ticket(), self.time_ticket()},
                )
                deps = {self._cache.ticket()}
                self.DeclareVectorOutputPort(
                    "actuation", n_u, self._calc_actuation_continuous, prerequisites_of_calc=deps
                )
                self.DeclareVectorOutputPort(
                    "diagnostics", n_d, self._calc_diagnostics_continuous, prerequisites_of_calc=deps
                )
            else:
                # Discrete state: held actuation, held diagnostics, BEM warm start.
                self._xd = self.DeclareDiscreteState(BasicVector_[T](np.zeros(n_u + n_d + 1)))
                self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
                self.DeclareInitializationDiscreteUpdateEvent(self._update)
                self.DeclareVectorOutputPort(
                    "actuation",
                    n_u,
                    self._calc_actuation_held,
                    prerequisites_of_calc={self.discrete_state_ticket(self._xd)},
                )
                self.DeclareVectorOutputPort(
                    "diagnostics",
                    n_d,
                    self._calc_diagnostics_held,
                    prerequisites_of_calc={self.discrete_state_ticket(self._xd)},
                )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other.params,
                other.gains,
                other.period,
                other.v_min,
                other.on_low_speed,
                converter=converter,
            )

        def _evaluate(self, context, guess=None):
            x = self._state_port.Eval(context)
            ref = self._ref_port.Eval(context)
            t = context.get_time()
            t = t.value() if hasattr(t, "value") else float(t)
            if self.on_low_speed == "idle" and _value(x[3]) < self.v_min:
                zero = 0 * x[3]
                return np.array([zero] * self._n_u), np.array([zero] * self._n_d)
            u, diag = eic_control(self.params, self.gains, x, ref, guess=guess, time=t, v_min=self.v_min)
            return u, np.array([diag[k] for k in DIAGNOSTIC_NAMES])

        def _calc_cache(self, context, value):
            u, d = self._evaluate(context)
            value.get_mutable_value().SetFromVector(np.concatenate([u, d]))

        def _calc_actuation_continuous(self, context, output):
            output.SetFromVector(self._cache.Eval(context).CopyToVector()[: self._n_u])

        def _calc_diagnostics_continuous(self, context, output):
            output.SetFromVector(self._cache.Eval(context).CopyToVector()[self._n_u :])

        def _update(self, context, discrete_state):
            held = _value(context.get_discrete_state(self._xd).CopyToVector())
            guess = held[-1] if held.any() else None  # the first sample has no warm start
            u, d = self._evaluate(context, guess)
            discrete_state.set_value(self._xd, np.concatenate([u, d, [d[0]]]))

        def _calc_actuation_held(self, context, output):
            output.SetFromVector(context.get_discrete_state(self._xd).CopyToVector()[: self._n_u])

        def _calc_diagnostics_held(self, context, output):
            held = context.get_discrete_state(self._xd).CopyToVector()
            output.SetFromVector(held[self._n_u : self._n_u + self._n_d])

    return Impl


EicController = EicController_[None]
