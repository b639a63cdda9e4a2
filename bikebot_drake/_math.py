"""Scalar-type-agnostic helpers for the single-source equations.

The equations in :mod:`bikebot_drake.plant.equations` must run unchanged on
floats, numpy arrays (batched, one column per sample), and numpy object
arrays of pydrake ``AutoDiffXd`` or ``symbolic.Expression``. Arithmetic and
``np.sin`` etc. already do; a branch on a value does not, so it goes through
:func:`where`.
"""

from __future__ import annotations

import contextlib
import types

import numpy as np
from pydrake.symbolic import Expression, Formula, if_then_else


def _is_formula(cond) -> bool:
    if isinstance(cond, Formula):
        return True
    arr = np.asarray(cond)
    return arr.dtype == object and arr.size > 0 and isinstance(arr.flat[0], Formula)


def _is_traced(cond) -> bool:
    if getattr(cond, "traced", False):
        return True
    arr = np.asarray(cond)
    return arr.dtype == object and arr.size > 0 and getattr(arr.flat[0], "traced", False)


_BOOLS = (bool, np.bool_)


def where(cond, a, b):
    """Elementwise ``a if cond else b``.

    Uses ``np.where`` for bool conditions (floats, AutoDiffXd, batches),
    ``symbolic.if_then_else`` when ``cond`` is a symbolic Formula, so the
    branch survives conversion to Expression, and a recorded selection when
    it is traced for the compiled path (:mod:`bikebot_drake._compile`). A 0-d result is returned as a
    scalar.
    """
    if type(cond) in _BOOLS or (type(cond) is np.ndarray and cond.dtype == np.bool_):
        out = np.where(cond, a, b)  # the common case first: no Formula or traced value to look for
    elif _is_formula(cond):
        out = np.vectorize(if_then_else, otypes=[object])(cond, a, b)
    elif _is_traced(cond):  # bikebot_drake._compile's recording scalar
        out = np.vectorize(lambda c, x, y: c.select(x, y), otypes=[object])(cond, a, b)
    else:
        out = np.where(cond, a, b)
    return out[()] if np.ndim(out) == 0 else out


def stack(rows) -> np.ndarray:
    """Stack scalar or same-shaped array rows along a new first axis, keeping
    object dtype for AutoDiffXd/Expression entries."""
    rows = [np.asarray(r) for r in rows]
    if rows and all(r.dtype.kind in "fbiu" and r.shape == rows[0].shape for r in rows):
        return np.array(rows, dtype=float)  # one shape, no objects: the same floats in one call
    shape = np.broadcast_shapes(*(r.shape for r in rows))
    dtype = object if any(r.dtype == object for r in rows) else float
    out = np.empty((len(rows),) + shape, dtype=dtype)
    for i, r in enumerate(rows):
        out[i, ...] = r
    return out


def errstate_for(T):
    """Floating-point error handling for evaluating the equations on scalar
    type T. Building symbolic if_then_else nodes leaves a spurious "invalid"
    flag that numpy reports after object-dtype ufuncs; for Expression that
    flag means nothing, so it is ignored. Floats and AutoDiffXd keep numpy's
    defaults, so a genuine NaN still warns."""
    return np.errstate(invalid="ignore") if T is Expression else contextlib.nullcontext()


def clip_symmetric(x, limit):
    """x within +-limit, as ``where`` so it also runs on AutoDiffXd and
    symbolic Expression."""
    return where(x > limit, limit + 0 * x, where(x < -limit, -limit + 0 * x, x))


def hypot(a, b):
    """sqrt(a^2 + b^2): ``np.hypot`` on floats and arrays, the formula on
    object arrays (symbolic Expression has no hypot)."""
    if np.asarray(a).dtype == object or np.asarray(b).dtype == object:
        return np.sqrt(a * a + b * b)
    return np.hypot(a, b)


#: The few array operations an iterative solver needs, for Python floats:
#: a loop written over ``ops`` (numpy for arrays, FLOAT_OPS for floats) runs
#: on both without numpy's cost per scalar call.
FLOAT_OPS = types.SimpleNamespace(
    abs=abs,
    all=bool,
    clip=lambda x, lo, hi: lo if x < lo else (hi if x > hi else x),
    where=lambda cond, a, b: a if cond else b,
)
