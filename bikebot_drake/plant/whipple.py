"""The Whipple-Carvallo bicycle with the gyrobalancer and a rear hub drive.

A dynamic bicycle in place of the paper's kinematic steering: rear frame
(with everything rigidly attached), fork and handlebar, two knife-edge
wheels rolling without slip (Meijaard, Papadopoulos, Ruina and Schwab,
Proc. R. Soc. A 463:1955-1982, 2007), plus the gimballed flywheel of
Eq. (11) on the rear frame. The equations come from Kane's method in
:mod:`bikebot_drake.plant.whipple_derivation`, generated once into
:mod:`bikebot_drake.plant.whipple_generated`; this module maps parameters,
solves M u' = F branch-free and wraps it as a :class:`Model` and the Drake
system :class:`WhipplePlant_`.

Conventions are the riderless plant's: frame N with X forward at yaw 0, Y
right, Z down; roll, yaw and steer positive to the right; the rear contact
C2 is at (x, y). The pivot axis is the rear frame's lateral axis, the spin
axis its downward vertical at pivot 0 (a positive pivot rate gives the roll
torque -I_z omega_s cos(pivot) pivot_rate of Eq. 11).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.scalar_conversion import TemplateSystem

from bikebot_drake import _compile
from bikebot_drake._math import stack
from bikebot_drake._templates import quick_scope_lookup
from bikebot_drake.params import BikebotParams
from bikebot_drake.plant import whipple_generated as gen
from bikebot_drake.plant.bikebot import STATE_NAMES as BIKEBOT_STATE_NAMES
from bikebot_drake.plant.model import Model, PlantSystem_

_RPM = 2.0 * math.pi / 60.0

#: Continuous state of WhipplePlant, in order, with units.
STATE_NAMES = (
    "x", "y", "yaw", "roll", "pitch", "steer", "pivot", "roll_rate", "steer_rate", "wheel_rate",
)  # fmt: skip
STATE_UNITS = ("m", "m", "rad", "rad", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s")
#: Input "actuation": rear hub torque, steer torque, pivot rate.
ACTUATION_NAMES = ("rear_torque", "steer_torque", "pivot_rate")
ACTUATION_UNITS = ("N m", "N m", "rad/s")
#: Output "derived" (functions of the state only).
DERIVED_NAMES = ("speed", "yaw_rate", "pitch_rate", "front_wheel_rate", "front_contact_height")
DERIVED_UNITS = ("m/s", "rad/s", "rad/s", "rad/s", "m")


def _f(default: float, unit: str, doc: str, rule: str = "nonnegative"):
    return field(default=default, metadata={"unit": unit, "doc": doc, "rule": rule})


@dataclass(frozen=True)
class WhippleParams:
    """Parameters of the Whipple-Carvallo bicycle (Meijaard 2007 Table 1, its
    symbols and frame: x forward, z down, origin at the rear contact) plus the
    gyrobalancer. Defaults: the benchmark bicycle, no flywheel. SI units.

    Inertias are about each body's mass centre in the benchmark frame at the
    upright reference; the wheels are axisymmetric (I_xx = I_zz).
    """

    w: float = _f(1.02, "m", "wheelbase", "positive")
    c: float = _f(0.08, "m", "trail")
    lam: float = _f(math.pi / 10.0, "rad", "steer axis tilt from vertical (pi/2 - head angle)", "angle")
    g: float = _f(9.81, "m/s^2", "gravity", "positive")
    rR: float = _f(0.3, "m", "rear wheel radius", "positive")
    mR: float = _f(2.0, "kg", "rear wheel mass")
    IRxx: float = _f(0.0603, "kg m^2", "rear wheel diametral inertia")
    IRyy: float = _f(0.12, "kg m^2", "rear wheel axial inertia")
    xB: float = _f(0.3, "m", "rear body mass centre, x", "real")
    zB: float = _f(-0.9, "m", "rear body mass centre, z (negative: above ground)", "real")
    mB: float = _f(85.0, "kg", "rear body mass", "positive")
    IBxx: float = _f(9.2, "kg m^2", "rear body inertia xx")
    IByy: float = _f(11.0, "kg m^2", "rear body inertia yy")
    IBzz: float = _f(2.8, "kg m^2", "rear body inertia zz")
    IBxz: float = _f(2.4, "kg m^2", "rear body inertia xz", "real")
    xH: float = _f(0.9, "m", "front frame mass centre, x", "real")
    zH: float = _f(-0.7, "m", "front frame mass centre, z", "real")
    mH: float = _f(4.0, "kg", "front frame (fork, handlebar) mass")
    IHxx: float = _f(0.05892, "kg m^2", "front frame inertia xx")
    IHyy: float = _f(0.06, "kg m^2", "front frame inertia yy")
    IHzz: float = _f(0.00708, "kg m^2", "front frame inertia zz")
    IHxz: float = _f(-0.00756, "kg m^2", "front frame inertia xz", "real")
    rF: float = _f(0.35, "m", "front wheel radius", "positive")
    mF: float = _f(3.0, "kg", "front wheel mass")
    IFxx: float = _f(0.1405, "kg m^2", "front wheel diametral inertia")
    IFyy: float = _f(0.28, "kg m^2", "front wheel axial inertia")
    I_z: float = _f(0.0, "kg m^2", "flywheel spin inertia (transverse: I_z / 2)")
    omega_s: float = _f(0.0, "rad/s", "flywheel spin rate")
    roll_fall: float = _f(
        30.0 * math.pi / 180.0, "rad", "roll beyond which the bike counts as fallen", "angle"
    )

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise ValueError(f"WhippleParams.{f.name} must be a finite real number, got {v!r}")
            rule = f.metadata["rule"]
            if rule == "positive" and not v > 0:
                raise ValueError(f"WhippleParams.{f.name} must be > 0, got {v!r}")
            if rule == "nonnegative" and not v >= 0:
                raise ValueError(f"WhippleParams.{f.name} must be >= 0, got {v!r}")
            if rule == "angle" and not -math.pi / 2 < v < math.pi / 2:
                raise ValueError(f"WhippleParams.{f.name} must lie in (-pi/2, pi/2) rad, got {v!r}")

    def replace(self, **changes) -> WhippleParams:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def benchmark() -> WhippleParams:
    """The benchmark bicycle of Meijaard et al. 2007, Table 1 (with rigid rider)."""
    return WhippleParams()


def bikebot(p: BikebotParams | None = None) -> WhippleParams:
    """The bikebot of the paper's Table 1 as a Whipple bicycle with flywheel.

    Mapping (Table 1 -> Meijaard's symbols): wheelbase w = l, trail c = l_t,
    steer tilt lam = eps, g = g, flywheel I_z and omega_s as given. The whole
    bike's mass m_b, mass centre (l_b, -h_b) and roll inertia J_b about G are
    kept exactly: the rear body takes what the wheels and the front frame do
    not. Table 1 has no wheel, fork or yaw/pitch values; the assumptions
    (a converted 26-inch mountain bike, Sec. 4.1):

    - wheel radii rR = rF = 0.33 m (26-inch tyres);
    - rear wheel with its hub motor mR = 5 kg, front wheel mF = 2 kg; axial
      inertias (2/3) m r^2 (the benchmark's ratio 0.12 / (2 * 0.3^2)),
      diametral half of that;
    - front frame (fork, handlebar, steering motor) as the benchmark's:
      mH = 4 kg with its inertias, mass centre 0.12 m behind the front
      contact (benchmark: 1.02 - 0.9) at 0.75 m height;
    - rear body: mass and mass centre from the totals; IBxx so that the
      total roll inertia about G is J_b; IBzz = 2 kg m^2 (a 40 kg frame
      with battery and rack spread over ~0.8 m), IByy = IBxx + IBzz (a
      planar body), IBxz = 0.

    Raises:
        ValueError: the parameters leave the rear body no mass or a negative
            roll inertia.
    """
    p = BikebotParams() if p is None else p
    r, mR, mF, mH = 0.33, 5.0, 2.0, 4.0
    xH, zH = p.l - 0.12, -0.75
    mB = p.m_b - mR - mF - mH
    if mB <= 0:
        raise ValueError(f"bikebot(): m_b = {p.m_b} kg leaves no mass for the rear body")
    xB = (p.m_b * p.l_b - mF * p.l - mH * xH) / mB
    zB = (-p.m_b * p.h_b + mR * r + mF * r - mH * zH) / mB
    IRyy, IFyy = 2.0 / 3.0 * mR * r**2, 2.0 / 3.0 * mF * r**2
    IRxx, IFxx = IRyy / 2, IFyy / 2
    b = benchmark()
    zG = -p.h_b
    others = (IRxx + mR * (-r - zG) ** 2 + IFxx + mF * (-r - zG) ** 2 + b.IHxx + mH * (zH - zG) ** 2) + mB * (
        zB - zG
    ) ** 2
    IBxx = p.J_b - others
    if IBxx <= 0:
        raise ValueError(
            f"bikebot(): J_b = {p.J_b} kg m^2 is below what wheels and fork carry ({others:.3g})"
        )
    IBzz = 2.0
    return WhippleParams(
        w=p.l, c=p.l_t, lam=p.eps, g=p.g,
        rR=r, mR=mR, IRxx=IRxx, IRyy=IRyy,
        xB=xB, zB=zB, mB=mB, IBxx=IBxx, IByy=IBxx + IBzz, IBzz=IBzz, IBxz=0.0,
        xH=xH, zH=zH, mH=mH, IHxx=b.IHxx, IHyy=b.IHyy, IHzz=b.IHzz, IHxz=b.IHxz,
        rF=r, mF=mF, IFxx=IFxx, IFyy=IFyy,
        I_z=p.I_z, omega_s=p.omega_s, roll_fall=p.roll_fall,
    )  # fmt: skip


BICYCLES = {"benchmark": benchmark, "bikebot": bikebot}


def geometric_parameters(p: WhippleParams) -> dict:
    """Meijaard's Table 1 -> the parameters of the generated equations (the
    steer-axis frame of sympy's Autolev port, GEOMETRIC_NAMES).

    The port measures lengths along the steer axis s = (sin lam, 0, cos lam)
    (pointing down) and the normal e = (cos lam, 0, -sin lam) (pointing
    forward-up) from the rear wheel centre and from the steer point (the
    foot of the perpendicular from the rear wheel centre to the steer axis);
    its frames are z-up, so the xz products of inertia change sign.
    """
    sl, cl = math.sin(p.lam), math.cos(p.lam)
    s, e = np.array([sl, 0.0, cl]), np.array([cl, 0.0, -sl])
    rear = np.array([0.0, 0.0, -p.rR])
    on_axis = np.array([p.w + p.c, 0.0, 0.0])  # where the steer axis meets the ground
    steer_pt = on_axis - ((on_axis - rear) @ s) * s
    B, H, Fc = np.array([p.xB, 0, p.zB]), np.array([p.xH, 0, p.zH]), np.array([p.w, 0, -p.rF])
    return {
        "rF": p.rF,
        "rR": p.rR,
        "htangle": math.pi / 2 - p.lam,
        "forkoffset": float((Fc - steer_pt) @ e),
        "forklength": float((Fc - steer_pt) @ s),
        "framelength": float((steer_pt - rear) @ e),
        "forkcg1": float(-(H - steer_pt) @ s),
        "forkcg3": float((H - steer_pt) @ e),
        "framecg1": float(-(B - rear) @ s),
        "framecg3": float((B - rear) @ e),
        "Iwr11": p.IRxx,
        "Iwr22": p.IRyy,
        "Iwf11": p.IFxx,
        "Iwf22": p.IFyy,
        "Iframe11": p.IBxx,
        "Iframe22": p.IByy,
        "Iframe33": p.IBzz,
        "Iframe31": -p.IBxz,
        "Ifork11": p.IHxx,
        "Ifork22": p.IHyy,
        "Ifork33": p.IHzz,
        "Ifork31": -p.IHxz,
        "mframe": p.mB,
        "mfork": p.mH,
        "mwf": p.mF,
        "mwr": p.mR,
        "g": p.g,
        "I_z": p.I_z,
        "omega_s": p.omega_s,
    }


def _det3(a):
    return (
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    )


def _solve3(a, b):
    """x with a x = b by Cramer's rule: arithmetic only (a: 3 x 3 nested
    entries, b: 3 entries, each a scalar or a batch)."""
    d = _det3(a)
    out = []
    for j in range(3):
        aj = [[b[i] if c == j else a[i][c] for c in range(3)] for i in range(3)]
        out.append(_det3(aj) / d)
    return out


_IND, _DEP = (0, 1, 2), (3, 4, 5)


def dependent_speeds(k: dict, q: dict, u_ind):
    """(yaw_rate, pitch_rate, front_wheel_rate) from (roll_rate, wheel_rate,
    steer_rate): the velocity constraints B u = 0 (M's bottom rows, generated
    on their own so that the forcing is not computed) solved."""
    B = gen.velocity_constraints(k, q)
    a = [[B[i, 3 + j] for j in range(3)] for i in range(3)]
    rhs = [-sum(B[i, j] * u_ind[j] for j in range(3)) for i in range(3)]
    return _solve3(a, rhs)


def gen_speed_names():
    return ("roll_rate", "wheel_rate", "steer_rate", "yaw_rate", "pitch_rate", "front_wheel_rate")


def reduced_mass_forcing(k: dict, q: dict, u: dict, inputs: dict):
    """S (3 x 3) and r (3) of S u_ind' = r, Kane's equations for the
    independent speeds (roll_rate, wheel_rate, steer_rate) with the
    dependent accelerations eliminated through the differentiated velocity
    constraints (block elimination, Cramer's rule: branch-free)."""
    M, F = gen.mass_forcing(k, q, u, inputs)
    A22 = [[M[3 + i, 3 + j] for j in range(3)] for i in range(3)]
    # Columns of A22^-1 A21 and A22^-1 F2.
    X = [_solve3(A22, [M[3 + i, j] for i in range(3)]) for j in range(3)]  # X[j][i]
    y = _solve3(A22, [F[3 + i, 0] for i in range(3)])
    S = [[M[i, j] - sum(M[i, 3 + m] * X[j][m] for m in range(3)) for j in range(3)] for i in range(3)]
    r = [F[i, 0] - sum(M[i, 3 + m] * y[m] for m in range(3)) for i in range(3)]
    return S, r


def accelerations(k: dict, q: dict, u: dict, inputs: dict):
    """(roll_rate', wheel_rate', steer_rate') from M u' = F."""
    return _solve3(*reduced_mass_forcing(k, q, u, inputs))


def pitch_for(p: WhippleParams, roll, steer, iterations: int = 8):
    """Rear frame pitch (rad) that keeps the front wheel on the ground at
    ``roll`` and ``steer``: Newton on the holonomic constraint from pitch 0,
    a fixed number of steps (0 upright to roundoff; |error| < 1e-12 rad within 45 deg
    of lean and steer). Floats or batches."""
    k = geometric_parameters(p)
    pitch = 0.0 * np.asarray(roll, float)
    h = 1e-7
    for _ in range(iterations):
        f = gen.holonomic(k, {"roll": roll, "pitch": pitch, "steer": steer})[0, 0]
        fp = gen.holonomic(k, {"roll": roll, "pitch": pitch + h, "steer": steer})[0, 0]
        pitch = pitch - f * h / (fp - f)
    return pitch


class WhippleModel(Model):
    """The Whipple-Carvallo bicycle with gimballed flywheel and rear hub drive.

    Continuous state (:data:`STATE_NAMES`): x, y (m; rear contact C2), yaw,
    roll, pitch (rear frame, held by the contact constraint), steer, pivot
    phi_w (rad), roll_rate, steer_rate (rad/s), wheel_rate (rad/s; the rear
    wheel's spin relative to the rear frame).

    Input "actuation": rear_torque (hub motor on the rear wheel, N m),
    steer_torque (N m, positive right), pivot_rate u_w (rad/s; the pivot
    servo is kinematic, as in the riderless plant).

    Derived: speed (of C2, m/s) = r_R (wheel_rate + pitch_rate), yaw_rate,
    pitch_rate, front_wheel_rate (rad/s) and front_contact_height (m; the
    holonomic constraint's drift, zero on an exact solution).

    Dynamics: x' = speed cos(yaw), y' = speed sin(yaw), yaw', pitch' from
    the velocity constraints; steer' = steer_rate, pivot' = pivot_rate; the
    three rates' derivatives from Kane's equations. The pitch is integrated,
    not projected: its drift is the front_contact_height output.

    Args:
        params: :class:`WhippleParams` (the benchmark by default), or a
            :class:`BikebotParams` mapped by :func:`bikebot`.
    """

    system_name = "WhipplePlant"
    state_names, state_units = STATE_NAMES, STATE_UNITS
    inputs = {"actuation": ACTUATION_NAMES}
    input_units = {"actuation": ACTUATION_UNITS}
    derived_names, derived_units = DERIVED_NAMES, DERIVED_UNITS

    def __init__(self, params: WhippleParams | BikebotParams | None = None):
        if params is None:
            params = benchmark()
        elif isinstance(params, BikebotParams):
            params = bikebot(params)
        if not isinstance(params, WhippleParams):
            raise TypeError(f"WhippleModel(params) needs a WhippleParams, got {type(params).__name__}")
        self.params = params
        self.k = geometric_parameters(params)
        self._fast_derived = None  # (compiled derived, k values, out), on the first float call

    compiles = True

    def __getstate__(self):
        return {**self.__dict__, "_fast_derived": None}  # compiled functions stay in their process

    def compiled_dynamics(self):
        """(f, parameter values) as :meth:`Model.compiled_dynamics`:
        :meth:`dynamics` traced with the geometric parameters (``self.k``)
        as inputs and compiled; None when BIKEBOT_COMPILE=off."""
        if not _compile.enabled():
            return None
        fn, names = _compiled("dynamics", _compile.backend())
        return fn, np.array([self.k[n] for n in names], float)

    def _q(self, x):
        return {"roll": x[3], "pitch": x[4], "steer": x[5], "pivot": x[6]}

    def _speeds(self, x):
        q = self._q(x)
        ind = [x[7], x[9], x[8]]  # roll_rate, wheel_rate, steer_rate
        yaw_rate, pitch_rate, front = dependent_speeds(self.k, q, ind)
        u = dict(zip(gen_speed_names(), [*ind, yaw_rate, pitch_rate, front], strict=True))
        return q, u

    def dynamics(self, x, inputs):
        a = inputs["actuation"]
        q, u = self._speeds(x)
        acts = {"rear_torque": a[0], "steer_torque": a[1], "pivot_rate": a[2]}
        droll, dwheel, dsteer = accelerations(self.k, q, u, acts)
        speed = self.k["rR"] * (u["wheel_rate"] + u["pitch_rate"])
        return stack(
            [
                speed * np.cos(x[2]),
                speed * np.sin(x[2]),
                u["yaw_rate"],
                x[7],
                u["pitch_rate"],
                x[8],
                a[2] + 0 * x[0],
                droll,
                dsteer,
                dwheel,
            ]
        )

    def derived(self, x):
        if type(x) is np.ndarray and x.dtype == float and x.shape == (len(STATE_NAMES),):
            if self._fast_derived is None:
                fast = _compile.enabled() and _compiled("derived", _compile.backend())
                self._fast_derived = (
                    (fast[0], np.array([self.k[n] for n in fast[1]], float), np.empty(len(DERIVED_NAMES)))
                    if fast
                    else False
                )
            if self._fast_derived:
                fn, k, out = self._fast_derived
                try:
                    if fn(x, k, out) == 1.0:
                        return out.copy()
                except _compile.CompiledDomainError:
                    pass  # the generic path gives numpy's inf/NaN
        return self._derived(x)

    def _derived(self, x):
        q, u = self._speeds(x)
        return stack(
            [
                self.k["rR"] * (u["wheel_rate"] + u["pitch_rate"]),
                u["yaw_rate"],
                u["pitch_rate"],
                u["front_wheel_rate"],
                gen.holonomic(self.k, q)[0, 0],
            ]
        )

    def measured(self, x, accel=None):
        """What the paper's laws measure: the riderless plant's state
        (:data:`bikebot_drake.plant.bikebot.STATE_NAMES`, first axis) read
        off the Whipple state.

        x, y, yaw, roll, roll_rate and pivot are the same quantities in
        both models (rear contact, rear frame). steer: the paper's phi is
        the handlebar angle about the tilted steering axis, the Whipple's
        delta (Eq. 1's cos(eps) / cos(roll) is the projection to the ground:
        tan(phi_ground) = tan(delta) cos(eps) / cos(roll)), so steer = delta.
        speed: the rear contact's, r_R (wheel_rate + pitch_rate). accel is
        no Whipple state (it depends on the torque input): ``accel`` (m/s^2)
        is passed in, the rear drive's commanded acceleration
        (:class:`bikebot_drake.controllers.steer_servo.WhippleServoLaw`);
        zero if None.
        """
        speed = self.derived(x)[0]
        accel = 0 * speed if accel is None else accel + 0 * speed
        values = {"speed": speed, "accel": accel}
        return stack([values[n] if n in values else x[STATE_NAMES.index(n)] for n in BIKEBOT_STATE_NAMES])

    def drive_mass(self) -> float:
        """kg: the mass a rear hub torque accelerates along the track
        (translation of every body plus both wheels' spin, rolling):
        m + I_Ryy / r_R^2 + I_Fyy / r_F^2, so rear_torque = drive_mass r_R a."""
        p = self.params
        return p.mR + p.mB + p.mH + p.mF + p.IRyy / p.rR**2 + p.IFyy / p.rF**2

    def upright_state(self, speed: float, **overrides) -> np.ndarray:
        """Upright straight running at ``speed`` (m/s) along +X, with
        ``overrides`` by state name (the pitch is solved for roll and steer)."""
        x = np.zeros(len(STATE_NAMES))
        x[9] = speed / self.params.rR
        for n, v in overrides.items():
            x[STATE_NAMES.index(n)] = v
        if "pitch" not in overrides:
            x[4] = pitch_for(self.params, x[3], x[5])
        return x


_COMPILED: dict = {}


def _compiled(what: str, backend: str):
    """(compiled function, names of its parameter argument): the generic
    ``WhippleModel.dynamics`` ("dynamics": f(x, actuation, k, out)) or its
    derived output ("derived": f(x, k, out)) traced with the geometric
    parameters as inputs, so one compilation serves every bicycle."""
    key = (what, backend)
    if key not in _COMPILED:
        tape = _compile.Tape()
        tracer = object.__new__(WhippleModel)
        names = list(geometric_parameters(benchmark()))
        tracer.k = dict(zip(names, tape.inputs("k", len(names)), strict=True))
        x = tape.inputs("x", len(STATE_NAMES))
        if what == "dynamics":
            out = tracer.dynamics(x, {"actuation": tape.inputs("actuation", len(ACTUATION_NAMES))})
            args = ["x", "actuation", "k"]
        else:
            out = tracer._derived(x)
            args = ["x", "k"]
        checked = range(len(args) - 1)
        fn = _compile.compile_traced(f"WhippleModel_{what}", tape, args, list(out), checked, into=True)
        _COMPILED[key] = fn, names
    return _COMPILED[key]


@TemplateSystem.define("WhipplePlant_", scope=sys.modules[__name__])
def WhipplePlant_(T):
    class Impl(PlantSystem_[T]):
        """:class:`WhippleModel` as a Drake system (:class:`PlantSystem_`):
        input port "actuation" (rear_torque, steer_torque, pivot_rate),
        output ports "state" (no direct feedthrough) and "derived".

        Args:
            params: :class:`WhippleParams` (the benchmark by default) or
                :class:`BikebotParams`.
            initial_state: the default state (upright at rest if None).
        """

        def _construct(self, params=None, initial_state=None, converter=None):
            PlantSystem_[T]._construct(self, WhippleModel(params), initial_state, converter=converter)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, other.initial_state, converter=converter)

    return Impl


with quick_scope_lookup():  # pydrake's lookup without inspect.stack (_templates)
    WhipplePlant = WhipplePlant_[None]
