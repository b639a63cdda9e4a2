"""TrajectorySource: a Drake system that outputs a reference trajectory."""

from __future__ import annotations

from pydrake.systems.framework import LeafSystem

from bikebot_drake._compile import CompiledDomainError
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
    ports, no state; the output depends on time only. A trajectory that
    compiles (:meth:`Trajectory.compiled_reference`) runs compiled.

    Args:
        trajectory: any :class:`Trajectory`.
    """

    def __init__(self, trajectory: Trajectory):
        super().__init__()
        if not isinstance(trajectory, Trajectory):
            raise TypeError(f"TrajectorySource needs a Trajectory, got {type(trajectory).__name__}")
        self.trajectory = trajectory
        self._fast = None  # (compiled reference, values), on the first evaluation
        self.DeclareVectorOutputPort(
            "reference",
            len(REFERENCE_NAMES),
            self._calc,
            prerequisites_of_calc={self.time_ticket()},
        )

    def _calc(self, context, output):
        t = context.get_time()
        if self._fast is None:
            fast = self.trajectory.compiled_reference()
            self._fast = (fast[0].call, fast[1]) if fast else False  # no wrapper frame
        if self._fast:
            fn, values = self._fast
            try:
                output.SetFromVector(fn((t,), values))
                return
            except CompiledDomainError:
                pass  # the generic path below has numpy's semantics
        output.SetFromVector(self.trajectory.reference_vector(t))
