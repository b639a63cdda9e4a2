"""TrajectorySource: a Drake system that outputs a reference trajectory."""

from __future__ import annotations

from pydrake.systems.framework import LeafSystem

from bikebot_drake.trajectories.library import Trajectory

#: Output "reference" of TrajectorySource: X_d, Y_d (m) and their first four
#: time derivatives (m/s, m/s^2, m/s^3, m/s^4), order-major.
REFERENCE_NAMES = (
    "x_d",
    "y_d",
    "x_d1",
    "y_d1",
    "x_d2",
    "y_d2",
    "x_d3",
    "y_d3",
    "x_d4",
    "y_d4",
)


class TrajectorySource(LeafSystem):
    """Outputs r_d(t) and its derivatives up to the 4th order.

    Output port "reference" (10): see :data:`REFERENCE_NAMES`. No input
    ports, no state; the output depends on time only.

    Args:
        trajectory: any :class:`Trajectory`.
    """

    def __init__(self, trajectory: Trajectory):
        super().__init__()
        if not isinstance(trajectory, Trajectory):
            raise TypeError(f"TrajectorySource needs a Trajectory, got {type(trajectory).__name__}")
        self.trajectory = trajectory
        self.DeclareVectorOutputPort(
            "reference",
            len(REFERENCE_NAMES),
            self._calc,
            prerequisites_of_calc={self.time_ticket()},
        )

    def _calc(self, context, output):
        output.SetFromVector(self.trajectory.reference_vector(context.get_time()))
