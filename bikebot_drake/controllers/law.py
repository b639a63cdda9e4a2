"""One sampled-law Drake system for every controller.

A controller is a pure law (STYLE.md, "The closed loop, written once"):

    outputs, new_memory = law(time, inputs, memory)

with ``inputs`` and ``outputs`` dicts of named vectors (first axis the
names, any trailing batch axes) and ``memory`` a vector with
:attr:`Law.memory_names`. The law holds its parameters and gains; it keeps
no state of its own between calls, so the same object serves a Drake
Simulator run, a batched sweep (one column per sample), the linearization
(AutoDiffXd) and, where the law is polynomial-friendly, symbolic analysis.

:class:`SampledLaw` is the thin Drake shell around any law: sampled every
``period`` s (zero-order hold), it keeps ``[memory, outputs]`` in one
discrete state, so warm starts, held outputs and modes live in the Context
and a Simulator can be reset, cloned and re-run. With ``period=None`` the
law is evaluated continuously (direct feedthrough); a law whose memory is a
continuous state there (the gyro's pivot servo) gives its rate through
:meth:`Law.memory_rate`.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector_, LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from bikebot_drake._templates import quick_scope_lookup


class NonFiniteOutputError(RuntimeError):
    """A law produced NaN or infinity: the run stops there instead of
    feeding it to the plant. Attributes: law (its name), names, time (s)."""

    def __init__(self, law: str, names, time: float):
        self.law, self.names, self.time = law, list(names), time
        shown = ", ".join(self.names[:4]) + (" ..." if len(self.names) > 4 else "")
        super().__init__(f"t = {time:.3f} s: non-finite output of {law}: {shown}")


class Law:
    """Interface of a pure control law.

    Subclasses set :attr:`name`, :attr:`inputs` and :attr:`outputs` (dicts
    mapping a port name to the names of its vector's entries, in order) and
    :attr:`memory_names`, and implement :meth:`__call__`. A law must not
    branch in Python on the values of its inputs: modes are chosen with
    :func:`bikebot_drake._math.where`, so it runs on batches.
    """

    name: str = "law"
    inputs: dict[str, tuple[str, ...]] = {}
    outputs: dict[str, tuple[str, ...]] = {}
    memory_names: tuple[str, ...] = ()
    #: True when period=None keeps the memory as a continuous state whose
    #: rate is :meth:`memory_rate`; otherwise the memory stays at its
    #: initial value in continuous time.
    continuous_memory: bool = False

    def initial_memory(self) -> np.ndarray:
        return np.zeros(len(self.memory_names))

    def __call__(self, time, inputs: dict, memory) -> tuple[dict, np.ndarray]:
        raise NotImplementedError

    def memory_rate(self, time, inputs: dict, memory, outputs: dict):
        raise NotImplementedError(f"{type(self).__name__} has no continuous memory")

    def held_sample(self, time: float, inputs: dict, memory):
        """The sample of :meth:`__call__` on float inputs as one flat
        sequence of floats, ``[new memory, outputs in port order]`` (what
        :class:`SampledLaw_` holds), or None to have the caller run
        :meth:`__call__`. A law whose float sample is compiled may give it
        here without building the outputs' arrays; it must equal
        ``__call__``'s, bit for bit. The default gives None."""
        return None

    def views(self) -> dict:
        """namedview classes of the law's ports and memory, by name."""
        out = {
            port: namedview(_camel(port), names) for port, names in {**self.inputs, **self.outputs}.items()
        }
        if self.memory_names:
            out["memory"] = namedview("Memory", self.memory_names)
        return out


def _camel(name: str) -> str:
    return "".join(part.capitalize() for part in name.split("_"))


def check_period(owner: str, period, allow_none: bool = True) -> None:
    """A period is None (continuous, where allowed) or a finite number > 0 s."""
    if period is None and allow_none:
        return
    ok = isinstance(period, (int, float)) and not isinstance(period, bool) and math.isfinite(period)
    if not (ok and period > 0):
        allowed = "None or > 0 s" if allow_none else "> 0 s"
        raise ValueError(f"{owner}.period must be {allowed}, got {period!r}")


def is_float_vector(v, n: int) -> bool:
    """Whether ``v`` is one float sample of a port of size ``n`` (a float64
    numpy vector of shape (n,)): what a law's compiled path takes; batches,
    AutoDiffXd and symbolic inputs run the generic path."""
    return type(v) is np.ndarray and v.dtype == np.float64 and v.shape == (n,)


@TemplateSystem.define("SampledLaw_", T_list=(float, AutoDiffXd), scope=sys.modules[__name__])
def SampledLaw_(T):
    class Impl(LeafSystem_[T]):
        """A pure :class:`Law` as a Drake LeafSystem.

        Input ports: one per ``law.inputs`` entry, sized by its names.
        Output ports: one per ``law.outputs`` entry.
        Discrete state (sampled): ``[memory, outputs...]``, updated every
        ``period`` s at ``offset`` and once at initialization, so the held
        outputs are the law's from t = 0 on.
        Continuous state (``period=None`` and ``law.continuous_memory``):
        the memory, with rate :meth:`Law.memory_rate`.

        Args:
            law: the Law instance (pure, so shared across scalar types).
            period: s, or None for the continuous-time law.
            offset: s, time of the first periodic sample; a law that reads
                another law's output of the same sample is offset after it
                (Drake computes simultaneous updates from the old state).
        """

        def _construct(self, law: Law, period=0.01, offset=0.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(law, Law):
                raise TypeError(f"SampledLaw(law) needs a Law, got {type(law).__name__}")
            check_period(type(law).__name__, period)
            if T not in getattr(law, "scalar_types", (float, AutoDiffXd)):
                raise TypeError(f"{type(law).__name__} does not support scalar type {T.__name__}")
            self.law, self.period, self.offset = law, period, offset
            self._in = {name: self.DeclareVectorInputPort(name, len(n)) for name, n in law.inputs.items()}
            self._sizes = {name: len(n) for name, n in law.outputs.items()}
            n_m, n_out = len(law.memory_names), sum(self._sizes.values())
            self._n_m = n_m
            slices, start = {}, n_m
            for name, size in self._sizes.items():
                slices[name] = (start, start + size)
                start += size
            self._slices = slices
            if period is None:
                self._declare_continuous(n_m, n_out)
                return
            x0 = np.concatenate([law.initial_memory(), np.zeros(n_out)])
            self._xd = self.DeclareDiscreteState(BasicVector_[T](x0))
            self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
            self.DeclareInitializationDiscreteUpdateEvent(self._update)
            held = {self.discrete_state_ticket(self._xd)}
            xd = self._xd
            for name, (a, b) in slices.items():
                if T is float:  # the held vector by reference, no _held frame (200 calls a simulated second)
                    calc = lambda c, o, a=a, b=b: o.SetFromVector(c.get_discrete_state(xd).value()[a:b])  # noqa: E731
                else:
                    calc = lambda c, o, a=a, b=b: o.SetFromVector(self._held(c)[a:b])  # noqa: E731
                self.DeclareVectorOutputPort(name, b - a, calc, prerequisites_of_calc=held)

        def _held(self, context):
            """The held [memory, outputs]: value() references a float state
            without a copy; AutoDiffXd and Expression states (object arrays)
            can only be copied out."""
            state = context.get_discrete_state(self._xd)
            return state.value() if T is float else state.CopyToVector()

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.law, other.period, other.offset, converter=converter)

        # -- evaluation ------------------------------------------------------
        def _inputs(self, context) -> dict:
            # a loop, not a comprehension: one frame fewer, 100 calls a simulated second
            inputs = {}
            for name, port in self._in.items():
                inputs[name] = port.Eval(context)
            return inputs

        def _call(self, context, memory, inputs=None):
            """(outputs, [new memory, outputs...] flat): the law's sample."""
            if inputs is None:
                inputs = self._inputs(context)
            outputs, new_memory = self.law(context.get_time(), inputs, memory)
            # axis=None flattens each piece (as reshape(-1) did) in the one call
            held = np.concatenate([new_memory, *(outputs[name] for name in self._sizes)], axis=None)
            # math.isfinite on the list: a tenth of np.all(np.isfinite(...)) on 20 floats
            if T is float and not all(map(math.isfinite, held.tolist())):
                flat = held[self._n_m :]
                names = [f"{port}.{n}" for port, ns in self.law.outputs.items() for n in ns]
                bad = [n for n, v in zip(names, flat, strict=True) if not np.isfinite(v)] or ["memory"]
                raise NonFiniteOutputError(self.law.name, bad, context.get_time())
            return outputs, held

        def _update(self, context, discrete_state):
            memory = context.get_discrete_state(self._xd).CopyToVector()[: self._n_m]
            inputs = self._inputs(context)
            if T is float:  # the law's flat float sample, when it has one (Law.held_sample)
                held = self.law.held_sample(context.get_time(), inputs, memory)
                if held is not None and all(map(math.isfinite, held)):
                    discrete_state.set_value(self._xd, np.array(held))
                    return
            discrete_state.set_value(self._xd, self._call(context, memory, inputs)[1])

        def _declare_continuous(self, n_m, n_out):
            self._continuous = self.law.continuous_memory and n_m > 0
            if self._continuous:
                self.DeclareContinuousState(BasicVector_[T](self.law.initial_memory()))
                # Only this case has a rate; Drake calls every subsystem's
                # DoCalcTimeDerivatives at every derivative of the diagram
                # (600 a simulated second in the "8"), so the sampled and
                # memoryless systems keep LeafSystem's (no Python call).
                self.__class__ = _with_memory_rate(type(self))
            self._cache = self.DeclareCacheEntry(
                "law",
                ValueProducer(
                    allocate=AbstractValue.Make(BasicVector_[T](n_m + n_out)).Clone, calc=self._calc_cache
                ),
                {self.all_input_ports_ticket(), self.all_state_ticket(), self.time_ticket()},
            )
            deps = {self._cache.ticket()}
            for name, (a, b) in self._slices.items():
                self.DeclareVectorOutputPort(
                    name,
                    b - a,
                    lambda c, o, a=a, b=b: o.SetFromVector(self._cache.Eval(c).CopyToVector()[a:b]),
                    prerequisites_of_calc=deps,
                )

        def _memory(self, context):
            if self._continuous:
                return context.get_continuous_state_vector().CopyToVector()
            return self.law.initial_memory().astype(float) + 0 * context.get_time()

        def _calc_cache(self, context, value):
            value.get_mutable_value().SetFromVector(self._call(context, self._memory(context))[1])

    return Impl


def _memory_rate_derivatives(self, context, derivatives):
    """DoCalcTimeDerivatives of a continuous-time law with continuous
    memory: the memory's rate, :meth:`Law.memory_rate`."""
    memory = self._memory(context)
    held = self._cache.Eval(context).CopyToVector()
    outputs = {name: held[a:b] for name, (a, b) in self._slices.items()}
    rate = self.law.memory_rate(context.get_time(), self._inputs(context), memory, outputs)
    derivatives.get_mutable_vector().SetFromVector(np.asarray(rate).reshape(-1))


_WITH_RATE: dict = {}


def _with_memory_rate(cls: type) -> type:
    """``cls`` (a SampledLaw_ instantiation or a subclass) with the memory
    rate as its DoCalcTimeDerivatives: the class of the systems whose law
    keeps continuous memory. pybind11 looks a Python override up on the
    instance's type, so the other systems, of ``cls`` itself, have none.
    Same name, module and docstring; a subclass, so isinstance and pydrake's
    scalar conversion (which constructs ``cls``'s template) see ``cls``."""
    if getattr(cls, "_has_memory_rate", False):
        return cls
    if cls not in _WITH_RATE:
        body = {
            "DoCalcTimeDerivatives": _memory_rate_derivatives,
            "_has_memory_rate": True,
            "__module__": cls.__module__,
            "__qualname__": cls.__qualname__,
            "__doc__": cls.__doc__,
        }
        _WITH_RATE[cls] = type(cls.__name__, (cls,), body)
    return _WITH_RATE[cls]


with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    SampledLaw = SampledLaw_[None]


def law_system(name: str, make, T_list=(float, AutoDiffXd)):
    """A named scalar-convertible Drake system template for one law: a thin
    :class:`SampledLaw_` subclass whose constructor is ``make``.

    ``make(*args, **kwargs)`` validates its arguments and returns ``(law,
    period, offset)``; its docstring is the system's. The instances are
    SampledLaw_ in every respect (ports, Context, scalar conversion); the
    class only names the block (``EicController_`` in a diagram, not
    ``SampledLaw_``). The template belongs to ``make``'s module.
    """

    @TemplateSystem.define(name, T_list=T_list, scope=sys.modules[make.__module__])
    def template(T):
        class Impl(SampledLaw_[T]):
            __doc__ = make.__doc__

            def _construct(self, *args, converter=None, **kwargs):
                law, period, offset = make(*args, **kwargs)
                SampledLaw_[T].__init__(self, law, period, offset, converter=converter)

            def _construct_copy(self, other, converter=None):
                SampledLaw_[T].__init__(self, other.law, other.period, other.offset, converter=converter)

        return Impl

    return template
