"""Truncated Taylor polynomials (jets) for exact derivatives along a curve.

A :class:`Jet` c[0] + c[1] t + ... + c[n] t^n is the Taylor polynomial of a
quantity along a curve t -> x(t), known modulo t^(n+1). Arithmetic and the
numpy functions the equations use (np.sin, np.cos, np.tan, np.arctan,
np.arctan2, np.sqrt) act on jets through ``__array_ufunc__``, so the
single-source equations of :mod:`bikebot_drake.plant.equations` and
:mod:`bikebot_drake.rider.equations` run on jets unchanged and return the
Taylor coefficients of their result: derivatives along the curve to working
precision, with no step to choose (Griewank and Walther, "Evaluating
Derivatives", Ch. 13).

A jet is a scalar to numpy: its coefficients hold the batch. Each may be a
float, a numpy array (samples along the last axis) or an object array of
AutoDiffXd, so a jet of AutoDiffXd carries derivatives with respect to the
inputs too. Vectors of jets are object arrays of jets (``stack`` builds
them), and arithmetic on those works element by element.

:func:`taylor_root` continues a root of a system of equations along a curve
of its parameters order by order (the implicit function theorem in Taylor
form); :func:`value_and_derivative` is the order-1 jet of a scalar function.
"""

from __future__ import annotations

import math

import numpy as np


class Jet:
    """Truncated Taylor polynomial sum_k c[k] t^k, k = 0..order.

    ``c[k]`` is the k-th derivative along the curve divided by k!. Jets of
    different orders combine at the lower order; any other operand (float,
    array, AutoDiffXd) is a constant.
    """

    __slots__ = ("c",)
    #: Nesting depth: a jet treats a jet of a deeper level as a constant
    #: coefficient and leaves an operation with a shallower one to it, so a
    #: jet in tau whose coefficients are jets in t (of a subclass with
    #: level 1) is a Taylor polynomial in tau of Taylor polynomials in t.
    level = 0

    def __init__(self, coefficients):
        self.c = tuple(coefficients)
        if not self.c:
            raise ValueError("Jet needs at least one coefficient")

    @property
    def order(self) -> int:
        return len(self.c) - 1

    def derivative(self, k: int):
        """d^k/dt^k at t = 0: k! c[k]."""
        return math.factorial(k) * self.c[k]

    def truncate(self, order: int) -> Jet:
        return _jet(self.c[: order + 1], type(self))

    def _kind(self, other) -> int:
        """1: a jet of this level; 0: a constant (a jet of a deeper level
        included); -1: a jet of a shallower level (it handles the operation)."""
        if isinstance(other, Jet):
            if other.level == self.level:
                return 1
            return 0 if other.level > self.level else -1
        _check_constant(other)
        return 0

    def __repr__(self):
        return f"Jet({list(self.c)!r})"

    # ------------------------------------------------------------ arithmetic

    def __add__(self, other):
        kind = self._kind(other)
        if kind < 0:
            return NotImplemented
        if kind:
            n = min(len(self.c), len(other.c))
            return _jet(tuple([a + b for a, b in zip(self.c[:n], other.c[:n], strict=True)]), type(self))
        return _jet((self.c[0] + other,) + self.c[1:], type(self))

    __radd__ = __add__

    def __neg__(self):
        return _jet(tuple([-a for a in self.c]), type(self))

    def __pos__(self):
        return self

    def __sub__(self, other):
        if self._kind(other) < 0:
            return NotImplemented
        return self + (-other)

    def __rsub__(self, other):
        return (-self) + other

    def __mul__(self, other):
        kind = self._kind(other)
        if kind < 0:
            return NotImplemented
        if kind:
            n = min(len(self.c), len(other.c))
            a, b = self.c, other.c
            return _jet(tuple([_cauchy(a, b, k) for k in range(n)]), type(self))
        return _jet(tuple([a * other for a in self.c]), type(self))

    __rmul__ = __mul__

    def __truediv__(self, other):
        kind = self._kind(other)
        if kind < 0:
            return NotImplemented
        if not kind:
            return _jet(tuple([a / other for a in self.c]), type(self))
        n = min(len(self.c), len(other.c))
        a, b, q = self.c, other.c, []
        for k in range(n):
            acc = a[k]
            for i in range(1, k + 1):
                acc = acc - b[i] * q[k - i]
            q.append(acc / b[0])
        return _jet(tuple(q), type(self))

    def __rtruediv__(self, other):
        self._kind(other)  # other is a constant here (a jet of this level takes __truediv__)
        return _jet((other + 0 * self.c[0],) + tuple(0 * a for a in self.c[1:]), type(self)) / self

    def __pow__(self, exponent):
        if not (isinstance(exponent, (int, np.integer)) and not isinstance(exponent, bool)):
            raise TypeError(f"Jet ** {exponent!r}: only integer powers are supported")
        if exponent < 0:
            return 1.0 / self**-exponent
        out = _jet((1.0 + 0 * self.c[0],) + tuple(0 * a for a in self.c[1:]), type(self))
        for _ in range(exponent):
            out = out * self
        return out

    # ------------------------------------------------------------- functions

    def _shift(self) -> Jet:
        """The derivative jet dx/dt, one order lower."""
        return _jet(tuple([(k + 1) * a for k, a in enumerate(self.c[1:])]), type(self))

    def _integrate(self, value, rate: Jet) -> Jet:
        """The jet with c[0] = value and d/dt = rate (rate of order n - 1)."""
        return _jet((value,) + tuple(r / (k + 1) for k, r in enumerate(rate.c)), type(self))

    def _sincos(self):
        s, c = [np.sin(self.c[0])], [np.cos(self.c[0])]
        da = self._shift().c  # (k+1) a_{k+1}
        for k in range(1, len(self.c)):
            # s' = c a', c' = -s a', coefficient k - 1 of each product
            s.append(sum(da[j] * c[k - 1 - j] for j in range(k)) / k)
            c.append(-sum(da[j] * s[k - 1 - j] for j in range(k)) / k)
        return _jet(tuple(s), type(self)), _jet(tuple(c), type(self))

    def sin(self):
        return self._sincos()[0]

    def cos(self):
        return self._sincos()[1]

    def tan(self):
        s, c = self._sincos()
        return s / c

    def arctan(self):
        if len(self.c) == 1:
            return _jet((np.arctan(self.c[0]),), type(self))
        low = self.truncate(self.order - 1)
        return self._integrate(np.arctan(self.c[0]), self._shift() / (1.0 + low * low))

    def sqrt(self):
        s0 = np.sqrt(self.c[0])
        s = [s0]
        for k in range(1, len(self.c)):
            acc = self.c[k]
            for j in range(1, k):
                acc = acc - s[j] * s[k - j]
            s.append(acc / (2 * s0))
        return _jet(tuple(s), type(self))

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        if method != "__call__" or kwargs:
            return NotImplemented
        fn = _UFUNCS.get(ufunc)
        if fn is None:
            return NotImplemented
        return fn(*inputs)


def _jet(c: tuple, cls=None) -> Jet:
    """A jet of class ``cls`` (default Jet) from a tuple of coefficients,
    without the checks of __init__ (the arithmetic builds many)."""
    j = object.__new__(cls or Jet)
    j.c = c
    return j


def _cauchy(a, b, k):
    acc = a[0] * b[k]
    for i in range(1, k + 1):
        acc = acc + a[i] * b[k - i]
    return acc


def _check_constant(x):
    if type(x) is np.ndarray and x.dtype == object and x.size and isinstance(x.flat[0], Jet):
        raise TypeError("Jet with an array of jets: index the array, or keep the batch in the coefficients")


def arctan2(y, x):
    """arctan2 of jets (either argument may be a constant, or a jet of a
    deeper level: a constant coefficient of the shallower one)."""
    jets = [j for j in (y, x) if isinstance(j, Jet)]
    if not jets:
        return np.arctan2(y, x)
    top = min(j.level for j in jets)
    cls = next(type(j) for j in jets if j.level == top)

    def at(j):
        return isinstance(j, Jet) and j.level == top

    n = min(j.order for j in jets if j.level == top)
    y0 = y.c[0] if at(y) else y
    x0 = x.c[0] if at(x) else x
    value = np.arctan2(y0, x0)
    if n == 0:
        return _jet((value,), cls)
    yl = y.truncate(n - 1) if at(y) else y
    xl = x.truncate(n - 1) if at(x) else x
    dy = y.truncate(n)._shift() if at(y) else 0.0
    dx = x.truncate(n)._shift() if at(x) else 0.0
    rate = (xl * dy - yl * dx) / (xl * xl + yl * yl)
    return _jet((value,) + tuple(r / (k + 1) for k, r in enumerate(rate.c)), cls)


def _unary(name):
    def f(x):
        return getattr(x, name)()

    return f


_UFUNCS = {
    np.add: lambda a, b: a + b if isinstance(a, Jet) else b.__radd__(a),
    np.subtract: lambda a, b: a - b if isinstance(a, Jet) else b.__rsub__(a),
    np.multiply: lambda a, b: a * b if isinstance(a, Jet) else b.__rmul__(a),
    np.true_divide: lambda a, b: a / b if isinstance(a, Jet) else b.__rtruediv__(a),
    np.power: lambda a, b: a**b,
    np.negative: lambda a: -a,
    np.positive: lambda a: a,
    np.square: lambda a: a * a,
    np.sin: _unary("sin"),
    np.cos: _unary("cos"),
    np.tan: _unary("tan"),
    np.arctan: _unary("arctan"),
    np.sqrt: _unary("sqrt"),
    np.arctan2: arctan2,
}


def coefficient(x, k: int, level: int = 0):
    """c[k] of a jet of nesting ``level``; a constant (a jet of another
    level too) has c[0] = x and no higher terms (0)."""
    if isinstance(x, Jet) and x.level == level:
        return x.c[k]
    return x if k == 0 else 0 * x


def constant(x, level: int = 0):
    """c[0] of a jet of nesting ``level``, or x itself."""
    return coefficient(x, 0, level)


def value_and_derivative(f, x):
    """(f(x), f'(x)) of a scalar function from one order-1 jet: exact, for
    any scalar type of x (float, array, AutoDiffXd)."""
    y = f(Jet((x, 1.0 + 0 * x)))
    return coefficient(y, 0), coefficient(y, 1)


def _solve(J, rhs):
    """J^-1 rhs for the 1x1 or 2x2 Jacobian of :func:`taylor_root` (closed
    form, so any scalar type and batch)."""
    if len(rhs) == 1:
        return [rhs[0] / J[0][0]]
    if len(rhs) == 2:
        det = J[0][0] * J[1][1] - J[0][1] * J[1][0]
        return [(J[1][1] * rhs[0] - J[0][1] * rhs[1]) / det, (J[0][0] * rhs[1] - J[1][0] * rhs[0]) / det]
    raise ValueError(f"taylor_root: {len(rhs)} unknowns; only 1 or 2 are supported")


def taylor_root(residual, root, params, order: int):
    """Taylor coefficients of x(t) solving residual(x(t), theta(t)) = 0.

    Order by order (the implicit function theorem): with x(t) known to order
    k - 1 and its k-th coefficient set to 0, the t^k coefficient of the
    residual is F_x x_k + (terms in x_0..x_{k-1} and theta alone), so
    x_k = -F_x^-1 [residual]_k. F_x is exact too, from order-1 jets in each
    unknown with theta held at theta(0).

    Args:
        residual: residual(xs, thetas) -> sequence of residual components,
            with xs and thetas sequences of jets or constants; it must be
            written with the arithmetic and functions :class:`Jet` supports.
        root: x(0), a sequence of 1 or 2 values solving residual = 0 at
            theta(0) (floats, arrays or AutoDiffXd).
        params: theta(t), a sequence of jets of order >= ``order`` (or
            constants, held along the curve). The unknowns' jets take the
            class (and nesting level) of the first jet among them, so a
            root can be continued along jets of any level.
        order: highest Taylor coefficient wanted.

    Returns:
        A list, one per unknown, of the coefficients (x_0, ..., x_order);
        the k-th derivative along the curve is k! x_k.
    """
    n = len(root)
    cls = next((type(t) for t in params if isinstance(t, Jet)), Jet)
    lv = cls.level

    def own(t):
        return isinstance(t, Jet) and t.level == lv

    theta0 = [constant(t, lv) for t in params]
    J = [[None] * n for _ in range(n)]
    for j in range(n):
        xs = [_jet((root[i], 1.0 + 0 * root[i]), cls) if i == j else root[i] for i in range(n)]
        F = residual(xs, theta0)
        for r in range(n):
            J[r][j] = coefficient(F[r], 1, lv)
    coeffs = [[x] for x in root]
    for k in range(1, order + 1):
        thetas = [t.truncate(k) if own(t) else t for t in params]
        xs = [_jet(tuple(c + [0 * c[0]]), cls) for c in coeffs]
        F = residual(xs, thetas)
        step = _solve(J, [coefficient(F[r], k, lv) for r in range(n)])
        for i in range(n):
            coeffs[i].append(-step[i])
    return coeffs
