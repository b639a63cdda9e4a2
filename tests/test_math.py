"""bikebot_drake/_math.py's stack and where on every kind of row and
condition: the numeric fast paths give what numpy's own stacking and
selection give, and the object, symbolic and traced cases keep their type."""

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Formula, Variable

from bikebot_drake import _compile
from bikebot_drake._math import errstate_for, stack, where


def test_stack_of_numbers_is_numpys_stack_as_floats():
    rng = np.random.default_rng(3)
    same = [rng.normal(size=5) for _ in range(4)]
    cases = [
        (same, np.stack(same)),
        ([1.5, 2, True, np.float64(-0.0)], np.array([1.5, 2.0, 1.0, -0.0])),  # ints and bools become floats
        ([np.arange(3), np.ones(3, bool)], np.array([[0.0, 1.0, 2.0], [1.0, 1.0, 1.0]])),
        ([rng.normal(size=(2, 3)), 0.5], None),  # shapes that broadcast
    ]
    for rows, want in cases:
        got = stack(rows)
        if want is None:
            want = np.stack(np.broadcast_arrays(*(np.asarray(r, float) for r in rows)))
        assert got.dtype == float and got.shape == want.shape
        assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want))


def test_stack_keeps_objects():
    x = AutoDiffXd(1.0, [1.0, 0.0])
    got = stack([x, 2.0])
    assert got.dtype == object and got.shape == (2,) and isinstance(got[0], AutoDiffXd)
    assert got[1] == 2.0
    e = stack([Expression(Variable("a")), np.array(1.0)])
    assert e.dtype == object and isinstance(e[0], Expression)


def test_where_selects_for_every_kind_of_condition():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([-1.0, -2.0, -3.0])
    mask = np.array([True, False, True])
    assert np.array_equal(where(mask, a, b), [1.0, -2.0, 3.0])
    for cond, want in ((True, 5.0), (np.bool_(False), 6.0), (np.asarray(True), 5.0), (1 > 2, 6.0)):
        got = where(cond, 5.0, 6.0)
        assert got == want and np.ndim(got) == 0 and not isinstance(got, np.ndarray)
    v = Variable("v")
    with errstate_for(Expression):  # if_then_else's spurious "invalid" flag
        f = where(Expression(v) > 0, Expression(v), -Expression(v))  # a Formula: if_then_else
    assert isinstance(Expression(v) > 0, Formula) and isinstance(f, Expression)
    assert f.Evaluate({v: -2.0}) == 2.0 and f.Evaluate({v: 3.0}) == 3.0
    tape = _compile.Tape()
    (t,) = tape.inputs("t", 1)
    traced = where(t > 0, t, 0.0)  # a traced condition is recorded, not evaluated
    assert isinstance(traced, _compile.Traced) and tape.nodes[traced.i][0] == "where"
