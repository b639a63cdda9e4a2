"""BikebotRiderPlant: the bikebot with a rider's trunk (Eqs. 1-4) as a Drake system.

The equations live in :mod:`bikebot_drake.rider.equations`; this module only
wires them into Drake, mirroring :class:`~bikebot_drake.plant.BikebotPlant`.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from bikebot_drake._math import errstate_for
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, NonFiniteError
from bikebot_drake.rider import equations as req
from bikebot_drake.rider.equations import STATE_NAMES


@TemplateSystem.define("BikebotRiderPlant_")
def BikebotRiderPlant_(T):
    class Impl(LeafSystem_[T]):
        """The bikebot with gyrobalancer carrying a rider's trunk (Sec. 2.1).

        Continuous state (in order,
        :data:`~bikebot_drake.rider.equations.STATE_NAMES`): BikebotPlant's
        x, y (m), yaw (rad), speed (m/s), accel (m/s^2), steer (rad), roll
        phi_b (rad), roll_rate (rad/s), pivot phi_w (rad), then trunk phi_h
        (rad, relative to the bike) and trunk_rate (rad/s).

        Input ports:
            "actuation": jerk u_r (m/s^3), steer_rate (rad/s), pivot_rate u_w
                (rad/s): BikebotPlant's contract, stops included.
            "trunk_torque": tau_h (N m), the rider's torque on the trunk about
                the seat's roll axis (reaction on the bike), Eq. (3)'s tau.

        Output port "state": the continuous state (no direct feedthrough).

        Dynamics: BikebotPlant's planar kinematics (Eqs. 1-2), and for q =
        [phi_b, phi_h] Eq. (3) with the Lagrangian closed forms of
        :mod:`~bikebot_drake.rider.equations` (flywheel and trail included).

        Args:
            params: :class:`BikebotParams`; the rider (m_h, h_h, h_s, l_s) must
                pass :func:`~bikebot_drake.rider.equations.check_rider`.

        Raises:
            ValueError: the rider is not physical (e.g. m_h > 150 kg, m_h = 0).
        """

        def _construct(self, params: BikebotParams | None = None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            params = BikebotParams() if params is None else params
            if not isinstance(params, BikebotParams):
                raise TypeError(
                    f"BikebotRiderPlant(params) needs a BikebotParams, got {type(params).__name__}"
                )
            req.check_rider(params)
            self.params = params
            state_index = self.DeclareContinuousState(len(STATE_NAMES))
            self.DeclareVectorInputPort("actuation", len(ACTUATION_NAMES))
            self.DeclareVectorInputPort("trunk_torque", 1)
            self.DeclareStateOutputPort("state", state_index)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, converter=converter)

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            u = self.get_input_port(0).Eval(context)
            tau = self.get_input_port(1).Eval(context)
            if T is float:
                values = np.concatenate([x, u, tau])
                if not np.all(np.isfinite(values)):
                    names = STATE_NAMES + ACTUATION_NAMES + ("trunk_torque",)
                    raise NonFiniteError(
                        context.get_time(),
                        [n for n, v in zip(names, values, strict=True) if not np.isfinite(v)],
                    )
            with errstate_for(T):
                xdot = req.plant_dynamics(self.params, x, u, tau[0])
            derivatives.get_mutable_vector().SetFromVector(xdot)

    return Impl


BikebotRiderPlant = BikebotRiderPlant_[None]
