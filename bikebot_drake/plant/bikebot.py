"""BikebotPlant: the riderless bikebot with gyrobalancer as a Drake system.

Planar kinematics with the nonholonomic constraint at the rear contact
(Eqs. 1-2), the roll dynamics of Eq. (12) with the gyro torque of Eq. (11),
and mechanical stops on steering and pivot. The equations themselves live in
:mod:`bikebot_drake.plant.equations`; this module only wires them into
Drake.
"""

from __future__ import annotations

import sys

import numpy as np
from pydrake.common.containers import namedview
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from bikebot_drake._math import errstate_for, stack
from bikebot_drake._templates import quick_scope_lookup
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.model import Model, model_system

#: Continuous state of BikebotPlant, in order, with units.
STATE_NAMES = ("x", "y", "yaw", "speed", "accel", "steer", "roll", "roll_rate", "pivot")
STATE_UNITS = ("m", "m", "rad", "m/s", "m/s^2", "rad", "rad", "rad/s", "rad")
#: Input "actuation" of BikebotPlant, in order, with units.
ACTUATION_NAMES = ("jerk", "steer_rate", "pivot_rate")
ACTUATION_UNITS = ("m/s^3", "rad/s", "rad/s")
#: Output "derived" of BikebotPlant (functions of the state only).
DERIVED_NAMES = ("yaw_rate", "steering_torque", "gravity_torque", "steer_at_stop", "pivot_at_stop")
DERIVED_UNITS = ("rad/s", "N m (righting: > 0 pushes toward -roll)", "N m", "1", "1")

BikebotState = namedview("BikebotState", STATE_NAMES)
BikebotActuation = namedview("BikebotActuation", ACTUATION_NAMES)


def derived_outputs(p: BikebotParams, state):
    """The plant's "derived" output as an array (first axis DERIVED_NAMES)."""
    s = BikebotState(state)
    speed, steer, roll, pivot = s.speed, s.steer, s.roll, s.pivot
    return stack(
        [
            eq.yaw_rate(p, speed, steer, roll),
            eq.steering_torque(p, speed, steer, roll),
            eq.gravity_torque(p, roll),
            eq.at_stop(steer, p.steer_max) + 0 * speed,
            eq.at_stop(pivot, p.phi_w_max) + 0 * speed,
        ]
    )


class RiderlessModel(Model):
    """The riderless bikebot with gyroscopic balancer (paper Sec. 3.1).

    Continuous state (in order, :data:`BikebotState`): x, y (m; rear contact
    C2 in frame N), yaw (rad), speed v_r (m/s), accel v_r' (m/s^2), steer
    phi (rad), roll phi_b (rad), roll_rate (rad/s), pivot phi_w (rad).

    Input "actuation": jerk u_r = v_r'' (m/s^3), steer_rate (rad/s),
    pivot_rate u_w (rad/s).

    Derived (functions of the state alone): yaw_rate (Eq. 1, rad/s),
    steering_torque (tau_s of Sec. 3.4, N m; a righting torque, > 0 pushes
    toward -roll), gravity_torque (N m, > 0 pushes toward +roll),
    steer_at_stop and pivot_at_stop (1.0 while the angle is at its stop,
    where a rate pushing further is cut). Signals that also depend on the
    actuation (yaw acceleration, gyro torque of Eq. 11, roll acceleration)
    are computed by :func:`bikebot_drake.plant.equations.signals` from logged
    state and actuation, or live by :class:`BikebotSignals`.

    Dynamics (:func:`~bikebot_drake.plant.equations.plant_dynamics`): x' = v
    cos(yaw), y' = v sin(yaw), yaw' from Eq. (1), speed' = accel, accel' =
    jerk, steer' = steer_rate, roll' = roll_rate, roll_rate' from Eq. (12)
    with the gyro torque of Eq. (11) and u_psi = d/dt Eq. (1), pivot' =
    pivot_rate. Steer and pivot stop at +-steer_max and +-phi_w_max: a rate
    beyond a stop is cut before it enters Eq. (12).
    """

    system_name = "BikebotPlant"
    state_names, state_units = STATE_NAMES, STATE_UNITS
    inputs = {"actuation": ACTUATION_NAMES}
    input_units = {"actuation": ACTUATION_UNITS}
    derived_names, derived_units = DERIVED_NAMES, DERIVED_UNITS
    compiles = True

    def dynamics(self, x, inputs):
        return eq.plant_dynamics(self.params, x, inputs["actuation"])

    def derived(self, x):
        return derived_outputs(self.params, x)


BikebotPlant_ = model_system(
    "BikebotPlant_",
    RiderlessModel,
    """:class:`RiderlessModel` as a Drake system (:class:`PlantSystem_`):
    input port "actuation", output ports "state" and "derived".

    Args:
        params: :class:`BikebotParams` (Table 1 by default).
        initial_state: the default state (zeros if None).
    """,
)
with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    BikebotPlant = BikebotPlant_[None]


class DisturbedRiderlessModel(RiderlessModel):
    """:class:`RiderlessModel` with a second input, "disturbance"
    (:data:`~bikebot_drake.plant.equations.DISTURBANCE_NAMES`): an external
    roll torque (N m, > 0 toward +roll; a lateral gust) added to Eq. (12),
    and the flywheel's spin rate (rad/s) in place of ``params.omega_s`` in
    Eq. (11) (a flywheel spinning down). Its dynamics are those of
    :func:`~bikebot_drake.plant.equations.plant_dynamics` with the
    disturbance; at zero torque and spin ``params.omega_s`` they equal the
    riderless model's. A separate model so that the undisturbed plant keeps
    its one input and its compiled function."""

    system_name = "DisturbedBikebotPlant"
    inputs = {"actuation": ACTUATION_NAMES, "disturbance": eq.DISTURBANCE_NAMES}
    input_units = {"actuation": ACTUATION_UNITS, "disturbance": eq.DISTURBANCE_UNITS}
    disturbance_port = "disturbance"

    def dynamics(self, x, inputs):
        return eq.plant_dynamics(self.params, x, inputs["actuation"], inputs["disturbance"])


DisturbedBikebotPlant_ = model_system(
    "DisturbedBikebotPlant_",
    DisturbedRiderlessModel,
    """:class:`DisturbedRiderlessModel` as a Drake system: input ports
    "actuation" and "disturbance", output ports "state" and "derived".

    Args:
        params: :class:`BikebotParams` (Table 1 by default).
        initial_state: the default state (zeros if None).
    """,
)
with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    DisturbedBikebotPlant = DisturbedBikebotPlant_[None]


@TemplateSystem.define("BikebotSignals_", scope=sys.modules[__name__])
def BikebotSignals_(T):
    class Impl(LeafSystem_[T]):
        """Derived signals that depend on state and actuation, for live logging.

        Input ports: "state" (BikebotPlant's state), "actuation" (the same
        actuation the plant receives). Output port "signals": the values of
        :func:`bikebot_drake.plant.equations.signals`, in the order of
        ``SIGNAL_NAMES`` (yaw_rate, yaw_accel, roll_accel, gyro_torque,
        steering_torque, gravity_torque, steer_rate_applied,
        pivot_rate_applied, steer_at_stop, pivot_at_stop).
        """

        def _construct(self, params: BikebotParams | None = None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.params = BikebotParams() if params is None else params
            if not isinstance(self.params, BikebotParams):
                raise TypeError(f"BikebotSignals(params) needs a BikebotParams, got {type(params).__name__}")
            ports = [
                self.DeclareVectorInputPort("state", len(STATE_NAMES)),
                self.DeclareVectorInputPort("actuation", len(ACTUATION_NAMES)),
            ]
            self.DeclareVectorOutputPort(
                "signals",
                len(eq.SIGNAL_NAMES),
                self._calc,
                prerequisites_of_calc={port.ticket() for port in ports},
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, converter=converter)

        def _calc(self, context, output):
            x = self.get_input_port(0).Eval(context)
            u = self.get_input_port(1).Eval(context)
            with errstate_for(T):
                s = eq.signals(self.params, x, u)
            output.SetFromVector(np.array([s[k] for k in eq.SIGNAL_NAMES]))

    return Impl


with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    BikebotSignals = BikebotSignals_[None]
