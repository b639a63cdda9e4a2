"""pydrake's template scope lookup without ``inspect.stack`` (import time, issue 12).

When a ``TemplateSystem`` adds an instantiation (``PlantSystem_[None]`` at
import), pydrake's ``scalar_conversion`` creates two ``TemplateMethod``
objects (``ToScalarType``, ``ToScalarTypeMaybe``) without a scope, and each
finds its module with ``cpp_template._get_module_from_stack``:
``inspect.getmodule(inspect.stack()[frame][0])``. ``inspect.stack`` builds a
``FrameInfo`` for every frame on the stack, reading its source lines, which
inside an import (and under pytest) is about 25 ms a call; the package's 18
instantiations at import took 0.44 s of its 1.0 s import
(docs/performance.md). :func:`quick_scope_lookup` swaps in the same lookup
on the same frame, ``inspect.getmodule(sys._getframe(frame))``, for the
duration of a ``with`` block: the same module, without the source lines.
"""

from __future__ import annotations

import contextlib
import inspect
import sys

from pydrake.common import cpp_template


def _module_of_frame(frame=2):
    """The module of the frame ``frame`` levels above this call, as
    ``cpp_template._get_module_from_stack(frame)`` finds it."""
    return inspect.getmodule(sys._getframe(frame))


@contextlib.contextmanager
def quick_scope_lookup():
    """pydrake's template scope lookup from ``sys._getframe`` inside the
    block (restored after it, also on an error); a pydrake without
    ``_get_module_from_stack`` is left as it is."""
    original = getattr(cpp_template, "_get_module_from_stack", None)
    if original is None:  # pragma: no cover - another pydrake
        yield
        return
    cpp_template._get_module_from_stack = _module_of_frame
    try:
        yield
    finally:
        cpp_template._get_module_from_stack = original
