"""BikebotRiderPlant: the bikebot with a rider's trunk (Eqs. 1-4) as a Drake system.

The equations live in :mod:`bikebot_drake.rider.equations`; this module only
wires them into Drake, mirroring :class:`~bikebot_drake.plant.BikebotPlant`.
"""

from __future__ import annotations

from bikebot_drake._templates import quick_scope_lookup
from bikebot_drake.plant.bikebot import ACTUATION_NAMES, ACTUATION_UNITS
from bikebot_drake.plant.model import Model, model_system
from bikebot_drake.rider import equations as req
from bikebot_drake.rider.equations import STATE_NAMES, STATE_UNITS


class RiderModel(Model):
    """The bikebot with gyrobalancer carrying a rider's trunk (Sec. 2.1).

    Continuous state (in order, :data:`RiderState`): BikebotPlant's x, y
    (m), yaw (rad), speed (m/s), accel (m/s^2), steer (rad), roll phi_b
    (rad), roll_rate (rad/s), pivot phi_w (rad), then trunk phi_h (rad,
    relative to the bike) and trunk_rate (rad/s).

    Inputs:
        "actuation": jerk u_r (m/s^3), steer_rate (rad/s), pivot_rate u_w
            (rad/s): BikebotPlant's contract, stops included.
        "trunk_torque": tau_h (N m), the rider's torque on the trunk about
            the seat's roll axis (reaction on the bike), Eq. (3)'s tau.

    Dynamics: BikebotPlant's planar kinematics (Eqs. 1-2), and for q =
    [phi_b, phi_h] Eq. (3) with the Lagrangian closed forms of
    :mod:`~bikebot_drake.rider.equations` (flywheel and trail included).

    Args:
        params: :class:`BikebotParams`; the rider (m_h, h_h, h_s, l_s) must
            pass :func:`~bikebot_drake.rider.equations.check_rider`.

    Raises:
        ValueError: the rider is not physical (e.g. m_h > 150 kg, m_h = 0).
    """

    system_name = "BikebotRiderPlant"
    state_names, state_units = STATE_NAMES, STATE_UNITS
    inputs = {"actuation": ACTUATION_NAMES, "trunk_torque": ("trunk_torque",)}
    input_units = {"actuation": ACTUATION_UNITS, "trunk_torque": ("N m",)}
    #: Eq. (3)'s closed forms trace (no branch on a value, every parameter a
    #: traced input): PlantSystem_ runs them compiled on floats
    #: (tests/test_compile.py holds the two paths to 1e-10).
    compiles = True

    def check(self, params):
        req.check_rider(params)

    def dynamics(self, x, inputs):
        return req.plant_dynamics(self.params, x, inputs["actuation"], inputs["trunk_torque"][0])


BikebotRiderPlant_ = model_system(
    "BikebotRiderPlant_",
    RiderModel,
    """:class:`RiderModel` as a Drake system (:class:`PlantSystem_`): input
    ports "actuation" and "trunk_torque", output port "state".

    Args:
        params: :class:`BikebotParams` with a physical rider.
        initial_state: the default state (zeros if None).
    """,
)
with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    BikebotRiderPlant = BikebotRiderPlant_[None]
