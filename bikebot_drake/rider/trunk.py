"""Trunk-torque drivers for the bikebot-rider model.

Two ways to drive the rider's trunk torque tau_h (Eq. 3's tau):

- :class:`TrunkLaw`: the rider as a passive inverted pendulum held by a
  stabilising PD law about the seat, tau_h = -k_p phi_h - k_d phi_h' (the
  rider keeps the trunk in line with the bike frame, as a stiff rider does).
  Its default gains (:meth:`TrunkLaw.for_params`) are k_p = 2 m_h g h_h,
  twice the trunk's toppling stiffness, and k_d critically damping the
  trunk on a fixed bike: m_h h_h^2 phi_h'' = -(k_p - m_h g h_h) phi_h
  - k_d phi_h', so k_d = 2 sqrt((k_p - m_h g h_h) m_h h_h^2). Table 1
  gives k_p = 206 N m/rad, k_d = 36 N m s/rad (poles -5.7, -5.7 rad/s).
- :class:`TrunkTorqueSeries`: a measured torque replayed from a time series
  (the paper's seat force/torque sensor, Sec. 4.1), validated for NaN,
  gaps and a non-monotonic time base. Replayed alone it drives an inverted
  pendulum open loop, which falls for any torque error, so
  :class:`TrunkTorqueDriver` adds it to a law (give a law with zero gains
  for the bare replay).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

from bikebot_drake.params import BikebotParams
from bikebot_drake.rider.equations import STATE_NAMES, RiderState


@dataclass(frozen=True)
class TrunkLaw:
    """tau_h = -k_p phi_h - k_d phi_h' (N m); k_p in N m/rad, k_d in N m s/rad."""

    k_p: float
    k_d: float

    def __post_init__(self):
        for name in ("k_p", "k_d"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"TrunkLaw.{name} must be a finite number >= 0, got {v!r}")

    @classmethod
    def for_params(cls, p: BikebotParams, stiffness: float = 2.0) -> TrunkLaw:
        """k_p = stiffness m_h g h_h and the critically damping k_d (module doc)."""
        if not stiffness > 1.0:
            raise ValueError(
                f"TrunkLaw.for_params: stiffness must be > 1 to hold the trunk, got {stiffness!r}"
            )
        k_p = stiffness * p.m_h * p.g * p.h_h
        return cls(k_p=k_p, k_d=2 * math.sqrt((k_p - p.m_h * p.g * p.h_h) * p.m_h * p.h_h**2))

    def torque(self, trunk, trunk_rate):
        """tau_h (N m) at trunk angle (rad) and rate (rad/s); any numpy scalar type."""
        return -self.k_p * trunk - self.k_d * trunk_rate


class TrunkTorqueSeries:
    """A measured trunk torque tau_h(t), linearly interpolated.

    Args:
        t: sample times (s), strictly increasing, at least 2.
        tau: torques (N m), same length, finite.
        max_gap: largest allowed spacing of samples (s); default 5 times the
            median spacing (a dropped-out sensor is a gap, not data).

    Raises:
        ValueError: lengths differ, fewer than 2 samples, NaN or infinity
            (names the sample and its time), a time that does not increase,
            or a gap longer than max_gap.
    """

    def __init__(self, t, tau, max_gap: float | None = None):
        t, tau = np.asarray(t, dtype=float), np.asarray(tau, dtype=float)
        if t.ndim != 1 or tau.shape != t.shape:
            raise ValueError(
                f"TrunkTorqueSeries: t and tau must be 1-D of equal length, got {t.shape}, {tau.shape}"
            )
        if t.size < 2:
            raise ValueError(f"TrunkTorqueSeries: needs at least 2 samples, got {t.size}")
        for name, x in (("t", t), ("tau", tau)):
            bad = np.nonzero(~np.isfinite(x))[0]
            if bad.size:
                i = int(bad[0])
                when = f" (t = {t[i]:g} s)" if name == "tau" and np.isfinite(t[i]) else ""
                raise ValueError(
                    f"TrunkTorqueSeries: {name}[{i}] is {float(x[i])}{when}: NaN or infinite sample"
                )
        dt = np.diff(t)
        back = np.nonzero(dt <= 0)[0]
        if back.size:
            i = int(back[0])
            raise ValueError(
                f"TrunkTorqueSeries: time base not strictly increasing at sample {i + 1} "
                f"(t = {t[i]:g} s then {t[i + 1]:g} s)"
            )
        max_gap = 5 * float(np.median(dt)) if max_gap is None else max_gap
        if not (math.isfinite(max_gap) and max_gap > 0):
            raise ValueError(f"TrunkTorqueSeries.max_gap must be > 0 s, got {max_gap!r}")
        gap = int(np.argmax(dt))
        if dt[gap] > max_gap * (1 + 1e-9):
            raise ValueError(
                f"TrunkTorqueSeries: gap of {dt[gap]:g} s after t = {t[gap]:g} s "
                f"exceeds max_gap = {max_gap:g} s"
            )
        self.t, self.tau, self.max_gap = t, tau, max_gap

    @property
    def span(self) -> tuple[float, float]:
        return float(self.t[0]), float(self.t[-1])

    def __call__(self, time: float) -> float:
        """tau_h (N m) at ``time`` (s).

        Raises:
            ValueError: ``time`` outside the series' span.
        """
        t0, t1 = self.span
        if not t0 <= time <= t1:
            raise ValueError(f"TrunkTorqueSeries: t = {time:g} s is outside the series [{t0:g}, {t1:g}] s")
        return float(np.interp(time, self.t, self.tau))

    @classmethod
    def load_csv(cls, path, max_gap: float | None = None) -> TrunkTorqueSeries:
        """Read a two-column CSV (time s, tau_h N m), with one header line."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"TrunkTorqueSeries: no such file {str(path)!r}")
        rows = []
        # line 1 is the header; a cell that is not a number is named, not read as NaN
        for line_no, line in enumerate(path.read_text().splitlines()[1:], start=2):
            if not line.strip():
                continue
            cells = line.split(",")
            if len(cells) != 2:
                raise ValueError(
                    f"TrunkTorqueSeries: {path} line {line_no}: expected 2 columns (t, tau_h), "
                    f"got {len(cells)}"
                )
            row = []
            for col, (name, cell) in enumerate(zip(("t_s", "tau_h_Nm"), cells, strict=True), start=1):
                try:
                    row.append(float(cell))
                except ValueError:
                    raise ValueError(
                        f"TrunkTorqueSeries: {path} line {line_no}, column {col} ({name}): "
                        f"{cell.strip()!r} is not a number"
                    ) from None
            rows.append(row)
        data = np.array(rows, dtype=float).reshape(-1, 2)
        return cls(data[:, 0], data[:, 1], max_gap)

    def save_csv(self, path) -> None:
        np.savetxt(
            path, np.column_stack([self.t, self.tau]), delimiter=",", header="t_s,tau_h_Nm", comments=""
        )


class TrunkTorqueDriver(LeafSystem):
    """tau_h = law(phi_h, phi_h') + series(t) as a Drake system.

    Input port "state": BikebotRiderPlant's state. Output port
    "trunk_torque" (N m, 1): direct feedthrough of the trunk angle and rate.

    Args:
        params: BikebotParams (for the law's check).
        law: TrunkLaw or None (no feedback).
        series: TrunkTorqueSeries or None (no replay).

    Raises:
        ValueError: neither given, or a law too soft to hold the trunk up
            (k_p <= m_h g h_h) without a series to replay.
    """

    def __init__(
        self, params: BikebotParams, law: TrunkLaw | None = None, series: TrunkTorqueSeries | None = None
    ):
        super().__init__()
        if law is None and series is None:
            raise ValueError("TrunkTorqueDriver needs a law, a series, or both")
        if law is not None and series is None and law.k_p <= params.m_h * params.g * params.h_h:
            raise ValueError(
                f"TrunkLaw.k_p = {law.k_p:g} N m/rad does not hold the trunk up: it must exceed "
                f"m_h g h_h = {params.m_h * params.g * params.h_h:g} N m/rad"
            )
        self.law, self.series = law, series
        port = self.DeclareVectorInputPort("state", len(STATE_NAMES))
        self.DeclareVectorOutputPort("trunk_torque", 1, self._calc, prerequisites_of_calc={port.ticket()})

    def _calc(self, context, output):
        x = self.get_input_port(0).Eval(context)
        tau = 0.0
        if self.law is not None:
            s = RiderState(x)
            tau += self.law.torque(s.trunk, s.trunk_rate)
        if self.series is not None:
            tau += self.series(context.get_time())
        output.SetFromVector([tau])
