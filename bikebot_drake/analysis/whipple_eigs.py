"""The Whipple bicycle linearized about upright straight running: Meijaard's
M, C1, K0, K2, the lean-steer eigenvalues against speed, the weave and
capsize speeds, and the lean row compared with the riderless plant's.

Everything is the Jacobian (AutoDiffXd, pydrake.forwarddiff) of the model's
own equations; nothing is restated. ``bikebot eigs --model whipple`` calls
:func:`eigen_sweep`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from pydrake.forwarddiff import jacobian

from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import equations as eq
from bikebot_drake.plant.whipple import (
    STATE_NAMES,
    WhippleModel,
    WhippleParams,
    gen_speed_names,
    reduced_mass_forcing,
)

#: The lean-steer states of Meijaard's linear model, in the order of A.
LEAN_STEER = ("roll", "steer", "roll_rate", "steer_rate")
_IDX = [STATE_NAMES.index(n) for n in LEAN_STEER]


def lean_steer_A(model: WhippleModel, speed: float) -> np.ndarray:
    """A (4 x 4, states :data:`LEAN_STEER`) at upright straight running at
    ``speed`` (m/s), zero inputs. The other states decouple there: x, y,
    yaw and pivot (no flywheel, or pivot 0) do not enter the lean-steer rows
    to first order, pitch and wheel_rate are even in lean and steer."""
    x0 = model.upright_state(speed)
    A = jacobian(lambda x: model.dynamics(x, {"actuation": np.zeros(3)}), x0)
    return A[np.ix_(_IDX, _IDX)]


def lean_steer_eigenvalues(model: WhippleModel, speeds) -> np.ndarray:
    """Eigenvalues (len(speeds) x 4, complex, 1/s), each row sorted by real
    part then imaginary part."""
    out = []
    for v in np.atleast_1d(np.asarray(speeds, float)):
        e = np.linalg.eigvals(lean_steer_A(model, float(v)))
        out.append(e[np.lexsort((e.imag, e.real))])
    return np.array(out)


def _max_real(model, v):
    return float(np.max(np.linalg.eigvals(lean_steer_A(model, v)).real))


def stable_band(model: WhippleModel, v_max: float = 10.0, step: float = 0.1) -> tuple[float, float]:
    """(weave speed, capsize speed) in m/s: the edges of the self-stable band
    where every lean-steer eigenvalue has a negative real part, each found
    by Brent's method (1e-13 m/s) on the largest real part between grid
    speeds where it changes sign, the grid spanning [0, v_max] in intervals
    of at most ``step`` m/s. NaN where the band has no such edge in that range."""
    for name, value in (("v_max", v_max), ("step", step)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (0 < value < math.inf):
            raise ValueError(f"stable_band: {name} must be a finite speed > 0 in m/s, got {value!r}")
    from scipy.optimize import brentq  # here: its import is 0.4 s (docs/performance.md)

    # the search range is [0, v_max] exactly: intervals of at most `step`
    grid = np.linspace(0.0, v_max, math.ceil(v_max / step - 1e-9) + 1)
    f = np.array([_max_real(model, v) for v in grid])
    up, down = np.nan, np.nan
    for a, b, fa, fb in zip(grid[:-1], grid[1:], f[:-1], f[1:], strict=True):
        if fa > 0 >= fb and np.isnan(up):
            up = brentq(lambda v: _max_real(model, v), a, b, xtol=1e-13)
        elif fa < 0 <= fb and not np.isnan(up) and np.isnan(down):
            down = brentq(lambda v: _max_real(model, v), a, b, xtol=1e-13)
    return up, down


@dataclass(frozen=True)
class BenchmarkMatrices:
    """Meijaard's M q'' + v C1 q' + (g K0 + v^2 K2) q = f, q = (roll, steer);
    M in kg m^2, C1 in kg m, K0 in kg m, K2 in kg."""

    M: np.ndarray
    C1: np.ndarray
    K0: np.ndarray
    K2: np.ndarray


def _lean_steer_terms(model: WhippleModel, speed: float):
    """(M, C, K) of the lean-steer rows of Kane's equations (reduced to the
    independent speeds) at upright straight running at ``speed``."""
    x0 = model.upright_state(speed)
    rows = [0, 2]  # roll_rate, steer_rate among (roll_rate, wheel_rate, steer_rate)

    def residual(z):
        x = np.array(x0, dtype=object)
        x[3], x[5], x[7], x[8] = z[0], z[1], z[2], z[3]
        q, u = model._speeds(x)
        S, r = reduced_mass_forcing(model.k, q, u, {"rear_torque": 0, "steer_torque": 0, "pivot_rate": 0})
        return np.array([r[i] for i in rows])

    J = jacobian(residual, np.array([0.0, 0.0, 0.0, 0.0]))
    q, u = model._speeds(x0)
    S, _ = reduced_mass_forcing(model.k, q, u, {"rear_torque": 0, "steer_torque": 0, "pivot_rate": 0})
    M = np.array([[float(S[i][j]) for j in rows] for i in rows])
    return M, -J[:, 2:], -J[:, :2]


def benchmark_matrices(model: WhippleModel) -> BenchmarkMatrices:
    """M, C1, K0, K2 of the model, from its lean-steer terms at 0 and 1 m/s
    (C is linear in v and K quadratic, so two speeds give them exactly)."""
    M, _, K_0 = _lean_steer_terms(model, 0.0)
    _, C_1, K_1 = _lean_steer_terms(model, 1.0)
    return BenchmarkMatrices(M=M, C1=C_1, K0=K_0 / model.params.g, K2=K_1 - K_0)


def kinematic_lean_row(p: BikebotParams, speed: float) -> dict:
    """The riderless plant's roll equation, Eq. (12) with the steer as a
    prescribed input, linearized upright at ``speed`` and written as
    Meijaard's lean row: M_rr roll'' + M_rs steer'' + C_rr roll' + C_rs
    steer' + K_rr roll + K_rs steer = 0 (kg m^2, N m s, N m), from the
    Jacobian of :func:`equations.plant_dynamics` (with constant speed,
    u_psi the derivative of Eq. (1)). The flywheel's inertia is in J_t."""
    x0 = np.array([0, 0, 0, speed, 0, 0, 0, 0, 0], float)
    J_t = eq.roll_inertia(p, 0.0)

    def roll_accel(z):  # z = roll, steer, roll_rate, steer_rate
        x = np.array(x0, dtype=object)
        x[6], x[5], x[7] = z[0], z[1], z[2]
        return eq.plant_dynamics(p, x, np.array([0, z[3], 0], dtype=object))[7]

    g = jacobian(roll_accel, np.zeros(4))
    # J_t roll'' = J_t g . z  ->  residual coefficients -J_t g.
    return {
        "M_rr": J_t,
        "M_rs": 0.0,
        "C_rr": -J_t * g[2],
        "C_rs": -J_t * g[3],
        "K_rr": -J_t * g[0],
        "K_rs": -J_t * g[1],
    }


def whipple_lean_row(wp: WhippleParams, speed: float) -> dict:
    """The same lean row from the Whipple model with parameters ``wp``."""
    M, C, K = _lean_steer_terms(WhippleModel(wp), speed)
    return {
        "M_rr": M[0, 0],
        "M_rs": M[0, 1],
        "C_rr": C[0, 0],
        "C_rs": C[0, 1],
        "K_rr": K[0, 0],
        "K_rs": K[0, 1],
    }


def kinematic_limit_params(p: BikebotParams) -> WhippleParams:
    """The Whipple bicycle in the riderless plant's limit: massless fork and
    wheels, no flywheel, the rear body the whole bike (m_b at (l_b, -h_b),
    roll inertia J_b about G, no xz product), wheelbase l, trail l_t, steer
    tilt eps. Wheel radii stay (a knife edge needs one; massless, they
    enter only the pitch geometry)."""
    return WhippleParams(
        w=p.l, c=p.l_t, lam=p.eps, g=p.g, rR=0.33, rF=0.33,
        mR=0.0, IRxx=0.0, IRyy=0.0, mF=0.0, IFxx=0.0, IFyy=0.0,
        mH=0.0, IHxx=0.0, IHyy=0.0, IHzz=0.0, IHxz=0.0, xH=p.l, zH=-0.5,
        mB=p.m_b, xB=p.l_b, zB=-p.h_b, IBxx=p.J_b, IByy=p.J_b + 1.0, IBzz=1.0, IBxz=0.0,
        I_z=0.0, omega_s=0.0,
    )  # fmt: skip


@dataclass(frozen=True)
class EigenSweep:
    """Lean-steer eigenvalues against speed and the self-stable band."""

    speeds_mps: np.ndarray
    eigenvalues: np.ndarray  # (n, 4) complex, 1/s
    weave_speed_mps: float
    capsize_speed_mps: float

    def to_json(self) -> dict:
        return {
            "model": "whipple",
            "state_names": list(LEAN_STEER),
            "speeds_mps": [float(v) for v in self.speeds_mps],
            "eigenvalues": [[[float(e.real), float(e.imag)] for e in row] for row in self.eigenvalues],
            "weave_speed_mps": _num(self.weave_speed_mps),
            "capsize_speed_mps": _num(self.capsize_speed_mps),
        }


def _num(x):
    return None if not np.isfinite(x) else float(x)


def eigen_sweep(*, params: WhippleParams, speeds) -> EigenSweep:
    """Eigenvalues at ``speeds`` (m/s) and the weave and capsize speeds."""
    model = WhippleModel(params)
    speeds = np.asarray(speeds, float)
    weave, capsize = stable_band(model, v_max=max(10.0, float(speeds.max(initial=0.0))))
    return EigenSweep(speeds, lean_steer_eigenvalues(model, speeds), weave, capsize)


__all__ = [
    "LEAN_STEER",
    "BenchmarkMatrices",
    "EigenSweep",
    "benchmark_matrices",
    "eigen_sweep",
    "gen_speed_names",
    "kinematic_lean_row",
    "kinematic_limit_params",
    "lean_steer_A",
    "lean_steer_eigenvalues",
    "stable_band",
    "whipple_lean_row",
]
