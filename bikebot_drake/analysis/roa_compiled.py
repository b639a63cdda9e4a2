"""The compiled batch of the regions of attraction (issue 12).

:func:`~bikebot_drake.analysis.roa.simulate_batch` runs the sampled closed
loop on numpy batches. Here the same loop runs as one numba kernel that
takes the initial conditions one after the other and each through the
whole horizon, calling functions that ``_compile`` generated from the
generic sources:

- the plant's derivative: :meth:`RiderlessModel.dynamics
  <bikebot_drake.plant.bikebot.RiderlessModel.dynamics>` traced
  (``Model.compiled_dynamics``'s source), and
  :func:`~bikebot_drake.plant.equations.stopped_rate` traced for the hit
  times of the stops;
- the EIC law: the pieces of :mod:`bikebot_drake.controllers.eic_compiled`
  (``eic_root_args``, ``bem_residual``, ``eic_at_root``) and the Newton
  loop of :func:`~bikebot_drake.controllers.eic_laws._newton`, its own text
  rewritten for numba by :func:`bikebot_drake._compile.ops_loop_source`;
- the gyro law: :meth:`GyroLaw.control
  <bikebot_drake.controllers.gyro.GyroLaw.control>` traced with the inputs
  :func:`~bikebot_drake.analysis.roa.simulate_batch` holds fixed (the
  stationary mode, the idle EIC law's zeros), its parameters constants.

What the kernel writes itself is the integration loop of ``roa.py``, step
for step: the sample (the law's memory per element, the first sample
without a warm start and with the pivot at rest), the ``substeps`` RK4
steps under the held actuation with the same operations in the same order,
each split at the exact hit time of a stop (``_step``), the fall check
after each substep and the removal of an element that falls, fails or
goes non-finite. An element whose Newton loop does not converge in its 30
steps (the generic path then brackets the root on a grid, or finds none
and fails the element) is handed back and run by the generic batch.
``tests/test_compile_batch.py`` checks the two paths against each other.

Only with numba (``_compile.backend() == "numba"``): the generated Python
of ``BIKEBOT_COMPILE=python`` would run this loop slower than the numpy
batch, so there, and with ``BIKEBOT_COMPILE=off``, the generic batch runs.
"""

from __future__ import annotations

import inspect
import math

import numpy as np

from bikebot_drake import _compile

#: Element status the kernel returns.
ALIVE, FELL, FAILED, DEFERRED = 0, 1, 2, 3
_CONTROLLERS = {"eic": 0, "gyro": 1}

# The generated module defines these (the traced functions); the kernel's
# text below is compiled there, not here.
RiderlessModel_dynamics = stopped_rate_c = eic_root_args = eic_at_root = None
bem_residual = bem_newton_loop = bem_newton_tolerance = gyro_control = None
_STOP_MARGIN = _ROLL_E = _G_INDEX = 0.0


def _bem_res(r, v, w, u, pw, pv):
    return bem_residual((r, v, w, u, pw), pv)[0]


def _sign(a):
    """np.sign on a float (0 at 0, NaN for NaN)."""
    if a > 0:
        return 1.0
    if a < 0:
        return -1.0
    return a


def _minimum(a, b):
    """np.minimum on floats: NaN if either is NaN."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a <= b else b


def _time_to_stop(angle, rate_cmd, limit):
    """roa._time_to_stops for one element and stop."""
    rate = stopped_rate_c((angle, rate_cmd, limit))[0]
    if rate != 0 and abs(angle) < limit:
        return (_sign(rate) * limit - angle) / rate
    return math.inf


def _rk4(x, u, h, pp, k1, k2, k3, k4, xs):
    """roa._rk4 for one element, in place, with the same operations."""
    RiderlessModel_dynamics(x, u, pp, k1)
    for i in range(9):
        xs[i] = x[i] + 0.5 * h * k1[i]
    RiderlessModel_dynamics(xs, u, pp, k2)
    for i in range(9):
        xs[i] = x[i] + 0.5 * h * k2[i]
    RiderlessModel_dynamics(xs, u, pp, k3)
    for i in range(9):
        xs[i] = x[i] + h * k3[i]
    RiderlessModel_dynamics(xs, u, pp, k4)
    for i in range(9):
        x[i] = x[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])


def _step(x, u, h, pp, steer_max, phi_w_max, k1, k2, k3, k4, xs):
    """roa._step for one element: h s under the held ``u``, split at the
    stops; True when a stop was reached."""
    left = h
    reached = False
    while True:
        t_s = _time_to_stop(x[5], u[1], steer_max)
        t_p = _time_to_stop(x[8], u[2], phi_w_max)
        first = _minimum(left, _minimum(t_s, t_p))
        stops = first < left
        dt = first * (1 - _STOP_MARGIN) if stops else left
        _rk4(x, u, dt, pp, k1, k2, k3, k4, xs)
        if not stops:
            return reached
        if t_s <= first:
            x[5] = _sign(x[5]) * steer_max
        if t_p <= first:
            x[8] = _sign(x[8]) * phi_w_max
        reached = True
        left = left - dt


def _finite(a):
    for v in a:
        if not math.isfinite(v):
            return False
    return True


def batch_kernel(
    x0, refs, ref_index, controller, gv, pv, pp, v_min, steer_max, phi_w_max, roll_fall, period, substeps,
    steps, final, status, target, saturated, samples, work,
):  # fmt: skip
    """The sampled closed loop of roa.simulate_batch per element (see the
    module's docstring); writes final (9, N), status, target, saturated
    and samples (the controller samples each element ran). ``work`` (7, 9):
    scratch for the state, the held actuation and the RK4 stages (handed
    in, so that the module compiles without numba's reference counting)."""
    n = x0.shape[1]
    x = work[0]
    u = work[1, :3]
    k1, k2, k3, k4, xs = work[2], work[3], work[4], work[5], work[6]
    h = period / substeps
    for j in range(n):
        for i in range(9):
            x[i] = x0[i, j]
        roll_e = 0.0
        warm = False
        prev = 0.0
        st = ALIVE
        hit = False
        ran = 0
        for k in range(steps):
            ran = k + 1
            ref = refs[ref_index[j], k]
            ok = True
            if controller == 0:
                finite, v, w, ue, pw = eic_root_args(x, ref, gv, pv)
                if finite != 1.0 or x[3] < v_min:
                    ok = False  # NonFiniteInputError, LowSpeedError: zero outputs
                    u[0] = u[1] = u[2] = 0.0
                else:
                    guess = roll_e if warm else math.atan(v * w / pv[_G_INDEX])
                    root, F = bem_newton_loop(guess, (v, w, ue, pw, pv), pv)
                    if not abs(F) < bem_newton_tolerance(pv):
                        st = DEFERRED
                        break
                    out = eic_at_root(x, ref, (root,), gv, pv)
                    u[0], u[1], u[2] = out[0], out[1], out[2]
                    roll_e = out[3 + _ROLL_E]
                    warm = True
            else:
                out = gyro_control(x, ref, (prev if k > 0 else 0.0,))
                u[0], u[1], u[2] = out[0], out[1], out[2]
                prev = out[2]
            if not _finite(u):
                ok = False
            down = False
            for _ in range(substeps):
                if _step(x, u, h, pp, steer_max, phi_w_max, k1, k2, k3, k4, xs):
                    hit = True
                if abs(x[6]) > roll_fall:
                    down = True
            bad = not _finite(x) or not ok
            if bad:
                st = FAILED
            elif down:
                st = FELL
            if st != ALIVE:
                break
        for i in range(9):
            final[i, j] = x[i]
        status[j] = st
        target[j] = roll_e if (st == ALIVE and controller == 0) else 0.0
        saturated[j] = hit
        samples[j] = ran


_KERNEL_FUNCTIONS = (_bem_res, _sign, _minimum, _time_to_stop, _rk4, _step, _finite, batch_kernel)
_KERNELS: dict = {}


def _trace_stopped_rate(backend):
    from bikebot_drake.plant import equations as eq

    tape = _compile.Tape()
    angle, rate, limit = tape.inputs("s", 3)
    return _compile.emit_source("stopped_rate_c", tape, ["s"], [eq.stopped_rate(angle, rate, limit)])


def _trace_gyro(law):
    """GyroLaw.control with the inputs roa.simulate_batch gives the gyro
    (stationary mode, the idle EIC law's zeros), traced in the state, the
    reference and the previous pivot rate."""
    from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES
    from bikebot_drake.controllers.supervisor import STATIONARY

    tape = _compile.Tape()
    x, ref, prev = tape.inputs("x", 9), tape.inputs("ref", 10), tape.inputs("prev", 1)
    zeros_u, zeros_d = np.zeros(3), np.zeros(len(DIAGNOSTIC_NAMES))
    u, _ = law.control(x, ref, zeros_u, zeros_d, float(STATIONARY), 0.0, 0.0, prev[0])
    return _compile.emit_source("gyro_control", tape, ["x", "ref", "prev"], list(u))


def _module_source(cfg, law) -> tuple[str, list, list]:
    """(source, plant parameter names, EIC parameter names) of the generated
    module for ``cfg``."""
    from bikebot_drake.controllers import eic_compiled, eic_laws
    from bikebot_drake.controllers.eic_laws import DIAGNOSTIC_NAMES, EicGains
    from bikebot_drake.plant.bikebot import RiderlessModel
    from bikebot_drake.plant.model import _compiled_dynamics

    backend = _compile.backend()
    plant_fn, plant_names = _compiled_dynamics(RiderlessModel, backend, cfg.params)
    eic_compiled.compiled_eic(cfg.params, EicGains())  # builds the pieces once per process
    root_args, at_root, residual, p_names, _ = eic_compiled._CACHE[backend]
    if cfg.controller == "gyro":
        gyro = _trace_gyro(law)
    else:  # never called: the kernel's gyro branch still needs a function to type
        gyro = "def gyro_control(x, ref, prev):\n    return (0.0, 0.0, 0.0)\n"
    tol = eic_laws.BEM_RELATIVE_TOLERANCE
    i = {n: k for k, n in enumerate(p_names)}
    parts = [
        "import math\n\nimport numpy as np\n",
        f"ALIVE, FELL, FAILED, DEFERRED = {ALIVE}, {FELL}, {FAILED}, {DEFERRED}",
        f"_STOP_MARGIN = {_stop_margin()!r}",
        f"_ROLL_E = {DIAGNOSTIC_NAMES.index('roll_e')}",
        f"_G_INDEX = {i['g']}",
        plant_fn.source,
        _trace_stopped_rate(backend),
        root_args.source,
        at_root.source,
        residual.source,
        _compile.FLOAT_OPS_SOURCE,
        _compile.ops_loop_source(eic_laws._newton, "bem_newton_loop", p_names, {"residual": "_bem_res"}),
        # solve_bem's acceptance test of Newton's root
        f"def bem_newton_tolerance(p):\n    return {tol!r} * p[{i['m_b']}] * p[{i['g']}] * p[{i['h_b']}]\n",
        gyro,
        *(_function_source(f) for f in _KERNEL_FUNCTIONS),
    ]
    return "\n\n".join(parts), plant_names, p_names


def _function_source(f) -> str:
    """The text of ``f`` from its ``def`` on: a decorator (mutmut's
    trampoline wraps every function it mutates) names nothing the generated
    module defines."""
    lines = inspect.getsource(f).splitlines(keepends=True)
    start = next(i for i, line in enumerate(lines) if line.startswith("def "))
    return "".join(lines[start:])


def _stop_margin() -> float:
    from bikebot_drake.analysis import roa

    return roa._STOP_MARGIN


def _entries(source: str) -> list[str]:
    return [line[4:].split("(")[0] for line in source.splitlines() if line.startswith("def ")]


def available() -> bool:
    """True when the compiled batch runs (numba present, compiling not off)."""
    return _compile.backend() == "numba"


def simulate_compiled(cfg, x0: np.ndarray, refs: np.ndarray | None = None, ref_index=None):
    """The batch of ``cfg`` from ``x0`` (9, N) in the kernel, or None when
    :func:`available` is False. Returns (final (9, N), status (N,) of
    ALIVE/FELL/FAILED/DEFERRED, target (N,), saturated (N,), samples (N,)); ``refs``
    (n_refs, steps, 10) and ``ref_index`` (N,) give each element its
    reference (default: the one of ``cfg``, sampled every period); samples
    (N,): the controller samples each element ran (its cost: samples x
    substeps RK4 steps)."""
    from bikebot_drake.analysis import roa
    from bikebot_drake.plant.model import _compiled_dynamics

    if not available():
        return None
    law = roa.loop_laws(cfg)
    module, p_names = kernel_module(cfg)
    kernel = module.batch_kernel
    _, plant_names = _compiled_dynamics(type(_riderless()), _compile.backend(), cfg.params)
    steps = int(round(cfg.horizon / cfg.period))
    if refs is None:
        refs = reference_table(cfg, steps)[None]
        ref_index = np.zeros(x0.shape[1], np.int64)
    n = x0.shape[1]
    final = np.empty((9, n))
    status = np.empty(n, np.int64)
    target = np.zeros(n)
    saturated = np.zeros(n, np.bool_)
    samples = np.zeros(n, np.int64)
    p = cfg.params
    kernel(
        np.ascontiguousarray(x0, float), np.ascontiguousarray(refs, float),
        np.asarray(ref_index, np.int64), _CONTROLLERS[cfg.controller],
        _compile.record_values(cfg.gains, _gain_names()), _compile.record_values(p, p_names),
        _compile.record_values(p, plant_names), float(getattr(law, "v_min", 0.0)), p.steer_max,
        p.phi_w_max, p.roll_fall, cfg.period, cfg.substeps, steps, final, status, target, saturated, samples,
        np.empty((7, 9)),
    )  # fmt: skip
    return final, status, target, saturated, samples


def kernel_module(cfg):
    """(the generated module of ``cfg``'s controller and parameters, the
    names of its parameter array): built, compiled or loaded once per
    process. Its functions (``RiderlessModel_dynamics``, ``eic_at_root``,
    ``bem_newton_loop``, ``batch_kernel``, ...) are numba functions;
    benchmarks/bench_roa.py times them one by one."""
    from bikebot_drake.analysis import roa

    key = (cfg.controller, cfg.params, cfg.gains, cfg.orbit, cfg.period)
    if key not in _KERNELS:
        source, _, p_names = _module_source(cfg, roa.loop_laws(cfg))
        _KERNELS[key] = _compile.compile_module("roa_batch", source, _entries(source), nrt=False), p_names
    return _KERNELS[key]


def reference_table(cfg, steps: int) -> np.ndarray:
    """(steps, 10): the reference of ``cfg`` at each sample, from the
    trajectory simulate_batch samples."""
    from bikebot_drake.analysis import roa

    traj = roa.trajectory(cfg)
    return np.array([traj.reference_vector(k * cfg.period) for k in range(steps)], float).reshape(steps, -1)


def _gain_names():
    from bikebot_drake.controllers import eic_compiled

    return eic_compiled._CACHE[_compile.backend()][4]


def _riderless():
    from bikebot_drake.plant.bikebot import RiderlessModel

    return object.__new__(RiderlessModel)
