"""The closed loop, composed once.

    integrator.py  IntegratorConfig: Drake's SimulatorConfig as plain data
    build.py       build_diagram(config): every scenario's Diagram, its
                   default context holding the scenario's initial state
    run.py         run(config=...): one Simulator run, one monitor, one Result

Import from the submodules (or from :mod:`bikebot_drake`); this package
imports nothing at import time, so the scenario configs may use
:mod:`bikebot_drake.loop.integrator` without a cycle.
"""
