"""Controllers: each a pure law (:class:`~bikebot_drake.controllers.law.Law`)
and its Drake system, one :class:`SampledLaw` shell for all:

    eic.py         EicLaw / EicController: controller C (Eqs. 6-15)
    gyro.py        GyroLaw / GyroBalancerController: C-bar's moving mode and
                   the stationary orbital mode (Eqs. 21-31)
    supervisor.py  SupervisorLaw / SwitchSupervisor: the switch (Sec. 3.4)
    law.py         Law, SampledLaw
    eic_laws.py, gyro_laws.py: the equations the laws are made of
"""

from bikebot_drake.controllers.eic import PAPER_PERIOD, EicController, EicController_, EicDiagnostics, EicLaw
from bikebot_drake.controllers.eic_laws import (
    DIAGNOSTIC_NAMES,
    DIAGNOSTIC_UNITS,
    V_MIN,
    BemInfeasibleError,
    EicError,
    EicGains,
    LowSpeedError,
    NonFiniteInputError,
)
from bikebot_drake.controllers.gyro import GyroBalancerController, GyroBalancerController_, GyroLaw
from bikebot_drake.controllers.law import Law, SampledLaw, SampledLaw_
from bikebot_drake.controllers.supervisor import (
    SupervisorLaw,
    SwitchConfig,
    SwitchSupervisor,
    SwitchSupervisor_,
)

__all__ = [
    "DIAGNOSTIC_NAMES",
    "DIAGNOSTIC_UNITS",
    "PAPER_PERIOD",
    "V_MIN",
    "BemInfeasibleError",
    "EicController",
    "EicController_",
    "EicDiagnostics",
    "EicLaw",
    "GyroBalancerController",
    "GyroBalancerController_",
    "GyroLaw",
    "Law",
    "SampledLaw",
    "SampledLaw_",
    "SupervisorLaw",
    "SwitchConfig",
    "SwitchSupervisor",
    "SwitchSupervisor_",
    "EicError",
    "EicGains",
    "LowSpeedError",
    "NonFiniteInputError",
]
