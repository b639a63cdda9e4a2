"""One model interface for every plant, and the one Drake system that wraps it.

A :class:`Model` declares what a plant is, in the manner of
BicycleParameters' ``_Model`` and python-control's ``NonlinearIOSystem``:
its state and input names and units, its parameters, its dynamics (a pure
function over floats, batches, AutoDiffXd and Expression), the functions of
the state it outputs, and what a controller measures. :class:`PlantSystem_`
turns any model into a Drake LeafSystem with no direct feedthrough; the
closed loop (:mod:`bikebot_drake.simulation`), the batched sweeps and the
linearization take the model, never a copy of its equations.

A new plant is one module: a Model subclass, and a one-line thin
``PlantSystem_`` subclass if it wants a class name of its own.
"""

from __future__ import annotations

import sys

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from bikebot_drake import _compile
from bikebot_drake._math import errstate_for
from bikebot_drake._templates import quick_scope_lookup
from bikebot_drake.params import BikebotParams


class NonFiniteError(FloatingPointError):
    """A float plant was asked for derivatives at a non-finite state or
    input. Raised instead of letting NaN reach the integrator, whose error
    control can otherwise loop without end. Attributes: time (s), names (the
    offending state or input components)."""

    def __init__(self, time, names, plant: str = "BikebotPlant"):
        self.time, self.names = time, names
        super().__init__(f"t = {time:.3f} s: non-finite {plant} input or state: {', '.join(names)}")


class Model:
    """Interface of a plant model.

    Class attributes:
        name: the system's name in a diagram ("plant").
        state_names, state_units: the continuous state, in order.
        inputs: dict input port name -> entry names; input_units likewise.
        derived_names, derived_units: the "derived" output (functions of
            the state alone); empty for none.
        roll_index: the state entry a fall is judged on.
        disturbance_port: the input port of external disturbances (a roll
            torque in N m and the flywheel's spin in rad/s,
            :data:`bikebot_drake.plant.equations.DISTURBANCE_NAMES`), or
            None when the model takes none (the paper's plants).

    Args:
        params: the model's parameter set (:class:`BikebotParams`);
            :meth:`check` validates it.
    """

    name = "plant"
    state_names: tuple[str, ...] = ()
    state_units: tuple[str, ...] = ()
    inputs: dict[str, tuple[str, ...]] = {}
    input_units: dict[str, tuple[str, ...]] = {}
    derived_names: tuple[str, ...] = ()
    derived_units: tuple[str, ...] = ()
    roll_name = "roll"
    disturbance_port: str | None = None
    #: Name used in messages (the Drake class that wraps the model).
    system_name = "plant"
    #: True when :meth:`dynamics` depends on nothing but its arguments and
    #: ``self.params``: the float path of :class:`PlantSystem_` then runs
    #: :meth:`compiled_dynamics`, the same method traced and compiled.
    compiles: bool = False

    def __init__(self, params: BikebotParams | None = None):
        params = BikebotParams() if params is None else params
        if not isinstance(params, BikebotParams):
            raise TypeError(f"{self.system_name}(params) needs a BikebotParams, got {type(params).__name__}")
        self.check(params)
        self.params = params

    def check(self, params: BikebotParams) -> None:
        """Raise ValueError if ``params`` do not suit the model."""

    def dynamics(self, x, inputs: dict):
        """x' for state ``x`` (first axis the state names) and ``inputs`` (a
        dict of input vectors, first axes their names)."""
        raise NotImplementedError

    def derived(self, x):
        """The "derived" output, first axis :attr:`derived_names`."""
        raise NotImplementedError

    def compiled_dynamics(self):
        """(f, parameter values) with ``f(x, *inputs, parameter values,
        out)`` writing x' of :meth:`dynamics` on floats, compiled
        (:mod:`bikebot_drake._compile`), into the float array ``out`` and
        returning 1.0 when x and the inputs are all finite (else 0.0); None
        when the model does not compile or BIKEBOT_COMPILE=off. One
        compilation per model class and backend: the parameters are
        arguments, not constants."""
        if not (self.compiles and _compile.enabled()):
            return None
        fn, names = _compiled_dynamics(type(self), _compile.backend(), self.params)
        return fn, _compile.record_values(self.params, names)

    def measured(self, x):
        """What a full-state controller measures (the state itself)."""
        return x

    def fallen(self, x) -> bool:
        """True where the bike has fallen: |roll| beyond ``params.roll_fall``."""
        # abs() is np.abs on arrays and numpy scalars, and a tenth of its
        # cost on one float (the run's monitor asks after every step)
        return abs(x[self.state_names.index(self.roll_name)]) > self.params.roll_fall

    def describe(self) -> str:
        rows = [f"{self.system_name}: state"]
        rows += [f"  {n} [{u}]" for n, u in zip(self.state_names, self.state_units, strict=True)]
        for port, names in self.inputs.items():
            units = self.input_units.get(port, ("",) * len(names))
            rows.append(
                f"input {port}: " + ", ".join(f"{n} [{u}]" for n, u in zip(names, units, strict=True))
            )
        return "\n".join(rows)


_COMPILED: dict = {}


def _compiled_dynamics(model_type: type, backend: str, params):
    key = (model_type, backend)
    if key not in _COMPILED:
        tape = _compile.Tape()
        tracer = object.__new__(model_type)  # a model whose params are traced inputs
        tracer.params, names = _compile.symbolic_record(tape, params, "p")
        x = tape.inputs("x", len(model_type.state_names))
        inputs = {port: tape.inputs(port, len(entries)) for port, entries in model_type.inputs.items()}
        xdot = tracer.dynamics(x, inputs)
        args = ["x", *inputs, "p"]
        checked = range(len(args) - 1)  # the state and the inputs
        name = f"{model_type.__name__}_dynamics"
        fn = _compile.compile_traced(name, tape, args, list(xdot), checked, into=True)
        _COMPILED[key] = fn, names
    return _COMPILED[key]


@TemplateSystem.define("PlantSystem_", scope=sys.modules[__name__])
def PlantSystem_(T):
    class Impl(LeafSystem_[T]):
        """Any :class:`Model` as a Drake system.

        Continuous state: ``model.state_names``. Input ports: one per
        ``model.inputs`` entry. Output ports: "state" (no direct
        feedthrough) and, when the model has any, "derived" (functions of
        the state alone). In float, a non-finite state or input raises
        :class:`NonFiniteError` naming the entries.

        Args:
            model: the Model.
            initial_state: the default state (zeros if None), so a default
                context starts the scenario without further setup.
        """

        def _construct(self, model: Model, initial_state=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(model, Model):
                raise TypeError(f"PlantSystem(model) needs a Model, got {type(model).__name__}")
            n = len(model.state_names)
            x0 = np.zeros(n) if initial_state is None else np.asarray(initial_state, float).reshape(-1)
            if x0.shape != (n,) or not np.all(np.isfinite(x0)):
                raise ValueError(f"{model.system_name}.initial_state must be {n} finite numbers, got {x0!r}")
            self.model, self.params, self.initial_state = model, model.params, x0
            self._fast = None  # (compiled dynamics, parameter values), on the first float call
            index = self.DeclareContinuousState(BasicVector_[T](x0))
            self._in = [self.DeclareVectorInputPort(n, len(v)) for n, v in model.inputs.items()]
            self.DeclareStateOutputPort("state", index)
            if model.derived_names:
                self.DeclareVectorOutputPort(
                    "derived",
                    len(model.derived_names),
                    self._calc_derived,
                    prerequisites_of_calc={self.all_state_ticket()},
                )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.model, other.initial_state, converter=converter)

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            if T is float:
                if self._fast is None:
                    fast = self.model.compiled_dynamics()
                    # the compiled function's own callable: about 600 calls a simulated second
                    out = np.empty(len(self.model.state_names))
                    single = self._in[0] if len(self._in) == 1 else None
                    self._fast = (fast[0].call, fast[1], out, single) if fast else False
                if self._fast:
                    fn, p, out, single = self._fast
                    try:
                        if single is not None:  # one input port (the riderless plant): no list
                            finite = fn(x, single.Eval(context), p, out)
                        else:
                            finite = fn(x, *[port.Eval(context) for port in self._in], p, out)
                    except _compile.CompiledDomainError:
                        finite = 0.0  # the generic path below gives numpy's inf/NaN instead
                    if finite == 1.0:
                        derivatives.SetFromVector(out)
                        return
                inputs = [port.Eval(context) for port in self._in]
                values = np.concatenate([x, *inputs])
                if not np.all(np.isfinite(values)):
                    self._raise_non_finite(context, values)
                inputs = dict(zip(self.model.inputs, inputs, strict=True))
            else:
                inputs = {port.get_name(): port.Eval(context) for port in self._in}
            with errstate_for(T):
                xdot = self.model.dynamics(x, inputs)
            derivatives.get_mutable_vector().SetFromVector(xdot)

        def _raise_non_finite(self, context, values):
            names = list(self.model.state_names) + [n for v in self.model.inputs.values() for n in v]
            bad = [n for n, v in zip(names, values, strict=True) if not np.isfinite(v)]
            raise NonFiniteError(context.get_time(), bad, self.model.system_name)

        def _calc_derived(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()
            with errstate_for(T):
                output.SetFromVector(self.model.derived(x))

    return Impl


with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    PlantSystem = PlantSystem_[None]


def model_system(name: str, model_type: type, doc: str | None = None):
    """A named scalar-convertible Drake system template for one Model: a
    thin :class:`PlantSystem_` subclass constructed as ``(params=None,
    initial_state=None)``, so a diagram names the block by the plant
    (``BikebotPlant_``) and ``.params`` is the model's. The template belongs
    to ``model_type``'s module."""

    @TemplateSystem.define(name, scope=sys.modules[model_type.__module__])
    def template(T):
        class Impl(PlantSystem_[T]):
            __doc__ = doc or model_type.__doc__

            def _construct(self, params=None, initial_state=None, converter=None):
                PlantSystem_[T].__init__(self, model_type(params), initial_state, converter=converter)

            def _construct_copy(self, other, converter=None):
                PlantSystem_[T].__init__(self, other.model, other.initial_state, converter=converter)

        return Impl

    return template
