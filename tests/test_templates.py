"""bikebot_drake/_templates.py: pydrake's template scope lookup from
sys._getframe finds the module inspect.stack finds, and is undone after
its block."""

import sys

import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common import cpp_template
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from bikebot_drake import _templates


def _lookups(frame):
    """(pydrake's lookup, the quick one) of the same frame, called at the
    same depth as pydrake calls them (from a function, for its caller's caller)."""

    def slow():
        return cpp_template._get_module_from_stack(frame)

    def quick():
        return _templates._module_of_frame(frame)

    return slow(), quick()


def test_the_quick_lookup_finds_the_module_pydrakes_finds():
    import json

    # frames 1 and 2 are in this module (the helpers); from json's decoder
    # calling back into this test, frames further up are in json
    seen = []
    json.loads("1", parse_int=lambda s: seen.extend(_lookups(k) for k in range(1, 6)) or int(s))
    for slow, quick in seen:
        assert slow is quick
    assert seen[0][0].__name__ == __name__ and any(m.__name__.startswith("json") for m, _ in seen)


def test_a_template_system_added_inside_the_block_is_the_one_added_outside():
    def define(name):
        @TemplateSystem.define(name, scope=sys.modules[__name__])
        def Template_(T):
            class Impl(LeafSystem_[T]):
                def _construct(self, converter=None):
                    LeafSystem_[T].__init__(self, converter)

                def _construct_copy(self, other, converter=None):
                    Impl._construct(self, converter=converter)

            return Impl

        return Template_

    outside_ = define("Outside_")
    outside = outside_[None]
    inside_ = define("Inside_")
    with _templates.quick_scope_lookup():
        inside = inside_[None]
    assert inside.ToScalarType._scope is outside.ToScalarType._scope
    assert inside.ToScalarTypeMaybe._scope is outside.ToScalarTypeMaybe._scope
    # scalar conversion works the same from either
    assert type(inside().ToAutoDiffXd()) is inside_[AutoDiffXd]
    assert type(outside().ToAutoDiffXd()) is outside_[AutoDiffXd]


def test_the_lookup_is_restored_after_the_block_and_after_an_error():
    original = cpp_template._get_module_from_stack
    with _templates.quick_scope_lookup():
        assert cpp_template._get_module_from_stack is _templates._module_of_frame
        with _templates.quick_scope_lookup():  # nested: the outer block's lookup comes back
            pass
        assert cpp_template._get_module_from_stack is _templates._module_of_frame
    assert cpp_template._get_module_from_stack is original
    with pytest.raises(ZeroDivisionError), _templates.quick_scope_lookup():
        raise ZeroDivisionError
    assert cpp_template._get_module_from_stack is original
