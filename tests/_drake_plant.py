"""The time derivatives a Drake plant system gives, for the tests that hold
its compiled and generic paths against each other (test_compile.py,
test_whipple_compile.py)."""

import numpy as np


def drake_derivatives(make_plant, x, u, setting: str, monkeypatch):
    """(derivatives (N, n), plant): with BIKEBOT_COMPILE=``setting`` (left set
    for the caller, as the plant reads it when built and when evaluated),
    ``make_plant()`` evaluated at the states ``x`` (n, N) with its input
    port 0 fixed to the columns of ``u``."""
    monkeypatch.setenv("BIKEBOT_COMPILE", setting)
    plant = make_plant()
    context = plant.CreateDefaultContext()
    out = []
    for j in range(x.shape[1]):
        context.SetContinuousState(x[:, j])
        plant.get_input_port(0).FixValue(context, u[:, j])
        out.append(plant.EvalTimeDerivatives(context).CopyToVector())
    return np.array(out), plant
