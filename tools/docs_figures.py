"""Re-measure the figures the docs quote from runs, and fail where they are stale.

The registry below lists, per doc, the quoted figures: each ``Quote`` names a
text *anchor* that occurs exactly once in the doc (whitespace collapsed) and
contains the numbers quoted; the numbers are read from the doc itself, in
order, and each is compared with a key of a *measurement* (a run of the
documented command, or the function it calls) within a stated tolerance.
A doc edit that removes or changes an anchor is reported (and caught in CI
by ``tests/test_docs_figures.py``, which checks the anchors only); a code
change that moves a figure is reported here, not in CI (the runs take
minutes).

Figures this tool does not re-measure are listed as ``Excluded`` with the
reason (a study of many runs, a timing), so that they are known, and their
anchors are checked too.

    python tools/docs_figures.py                 # every doc
    python tools/docs_figures.py --doc docs/gyro.md
    python tools/docs_figures.py --anchors-only  # the CI check, fast
    python tools/docs_figures.py --list          # the registry

Exit status: 0 every figure within its tolerance, 1 a stale figure or a
missing anchor, 2 bad input.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import re
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# a number (not an exponent such as the 2 of m^2), or a table cell "-" (quoted as
# "no value": the measurement must give None)
NUMBER = re.compile(r"(?<![\w.^])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?|(?<=\| )-(?= \|)")


@dataclass(frozen=True)
class Measurement:
    """A command (as the docs give it) and the function that runs it.

    ``run()`` returns a dict of named figures in the units the docs quote."""

    command: str
    run: Callable[[], dict]


@dataclass(frozen=True)
class Quote:
    """Numbers quoted in ``doc`` inside ``anchor``, against ``measure``.

    ``keys[i]`` is the measurement's key for the i-th number of the anchor
    (None: that number is not a figure of this measurement, e.g. a setting
    in the same sentence). ``tol``: "digits" (half a unit of the last quoted
    digit: the run is deterministic and the doc rounds), a float (absolute,
    in the quoted unit), "N%" (relative) or a tuple of those (the largest);
    "upper": the quoted number is a bound the measurement must not exceed.
    ``why`` says why that tolerance.
    """

    doc: str
    anchor: str
    measure: str
    keys: tuple
    tol: object = "digits"
    why: str = "a deterministic run; the doc rounds to the digits shown"


@dataclass(frozen=True)
class Excluded:
    """Figures deliberately not re-measured here, and why."""

    doc: str
    anchor: str
    why: str


def _norm(text: str) -> str:
    return re.sub(r"\s+", " ", text).strip()


# -- measurements -------------------------------------------------------------


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "bikebot_drake.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=_env(),
    )


def _env() -> dict:
    import os

    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("MPLBACKEND", "Agg")
    return env


def simulate(*args: str) -> dict:
    """``bikebot simulate ARGS --json``: the metrics, plus ``fell_at_s`` (the
    end time of a run that fell, else None) and, per switch i, ``switch{i}_t``
    and ``switch{i}_v``."""
    with tempfile.TemporaryDirectory(prefix="docs_figures_") as tmp:
        out = Path(tmp)
        proc = _cli("simulate", *args, "--out", str(out), "--json", str(out / "r.json"))
        if proc.returncode not in (0, 1):
            raise RuntimeError(
                f"bikebot simulate {' '.join(args)} exited {proc.returncode}: {proc.stderr.strip()}"
            )
        m = json.loads((out / "r.json").read_text())["metrics"]
    m["fell_at_s"] = m["sim_time_s"] if m.get("fell") else None
    m["completed_1"] = 1.0 if m.get("completed") else 0.0
    for i, s in enumerate(m.get("switches") or []):
        m[f"switch{i}_t"] = s.get("time_s", s.get("t"))
        m[f"switch{i}_v"] = s.get("speed_mps", s.get("speed"))
    for k in ("progress_slowed_fraction",):
        if m.get(k) is not None:
            m[k + "_pct"] = 100 * m[k]
    return m


def simulate_rider(*args: str) -> dict:
    """``bikebot simulate --model rider ARGS --json``: the rider's metrics as
    ``rider_NAME`` and, unless --no-compare, the riderless run's as
    ``riderless_NAME``; each with ``fell_at_s`` and ``end_s``."""
    with tempfile.TemporaryDirectory(prefix="docs_figures_") as tmp:
        out = Path(tmp)
        proc = _cli("simulate", "--model", "rider", *args, "--out", str(out), "--json", str(out / "r.json"))
        if proc.returncode not in (0, 1):
            raise RuntimeError(
                f"bikebot simulate {' '.join(args)} exited {proc.returncode}: {proc.stderr.strip()}"
            )
        data = json.loads((out / "r.json").read_text())
    m = {}
    for run in ("rider", "riderless"):
        for k, v in (data.get(run) or {}).items():
            m[f"{run}_{k}"] = v
        if data.get(run):  # None for the riderless run under --no-compare
            fell = data[run].get("end_cause") == "fell"
            m[f"{run}_fell_at_s"] = data[run]["sim_time_s"] if fell else None
            m[f"{run}_end_s"] = None if fell else data[run]["sim_time_s"]
    return m


def orbit_feasibility_cli() -> dict:
    """The lines ``bikebot orbit-feasibility`` prints, parsed."""
    with tempfile.TemporaryDirectory(prefix="docs_figures_") as tmp:
        proc = _cli("orbit-feasibility", "--out", tmp)
    if proc.returncode != 0:
        raise RuntimeError(f"bikebot orbit-feasibility exited {proc.returncode}: {proc.stderr.strip()}")
    text = proc.stdout
    pick = lambda pattern: float(re.search(pattern, text).group(1))  # noqa: E731
    return {
        "H": pick(r"I_z omega_s = ([\d.]+) N m s"),
        "A_max_deg": pick(r"largest holdable roll amplitude: ([\d.]+) deg"),
        "sin_pivot_max": pick(r"\|sin phi_w\| up to ([\d.]+)"),
        "H_need": pick(r"within Eq\. \(21\): ([\d.]+) N m s"),
        "H_ratio": pick(r"\(([\d.]+) x this flywheel"),
        "rpm_need": pick(r"omega_s = ([\d.]+) rpm"),
        "H50": pick(r"reports at this orbit: ([\d.]+) N m s"),
    }


def orbit_feasibility_paper_inertia() -> dict:
    """The same figures on the paper's m_b h_b^2 (OrbitGains(inertia="paper"))."""
    from bikebot_drake.controllers.gyro_laws import (
        OrbitGains,
        max_orbit_amplitude,
        momentum_for_orbit,
        orbit_requirements,
    )
    from bikebot_drake.params import BikebotParams

    p = BikebotParams()
    g = OrbitGains(b=1.0, amplitude=math.radians(2.0), inertia="paper")
    req = orbit_requirements(p, g)
    H = p.I_z * p.omega_s
    return {
        "A_max_deg": math.degrees(max_orbit_amplitude(p, g)),
        "H_need": momentum_for_orbit(p, g),
        "H50": req.sin_pivot_max * H / math.sin(math.radians(50.0)),
    }


def switching_speeds() -> dict:
    """The gyro's capacity, v2* at 20 deg, and ``v2_against_ratio``'s table."""
    from bikebot_drake.analysis.switching_speeds import capacity_crossing_speed, v2_against_ratio
    from bikebot_drake.params import BikebotParams
    from bikebot_drake.plant import equations as eq

    p = BikebotParams()
    out = {
        "capacity_Nm": float(eq.gyro_torque_capacity(p)),
        "v2_20deg": capacity_crossing_speed(p, math.radians(20.0), 1.0),
        "v2_20deg_R05": capacity_crossing_speed(p, math.radians(20.0), 0.5),
    }
    for row in v2_against_ratio(p, RATIOS, [math.radians(d) for d in STEER_DEG]):
        out[f"v2_{round(row['steer_limit_deg'])}deg_R{row['torque_ratio']:g}"] = row["v2_mps"]
    return out


RATIOS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0)
STEER_DEG = (5, 10, 20, 30, 40)


def bem_jump() -> dict:
    """2 atan(v^2 / (g R)) on the R = 4 m "8" (deg), the lean reversal at a step."""
    from bikebot_drake.params import BikebotParams

    g = BikebotParams().g
    return {f"lean_jump_v{v:g}": math.degrees(2 * math.atan(v * v / (g * 4.0))) for v in (2.1, 2.6)}


LIN_SPEEDS = (0.55, 0.6, 0.7, 1.0, 1.2, 1.9, 2.1, 2.6, 3.0, 4.0)


def linearization() -> dict:
    """Controller C's roll pair (the modes of largest |imag|) at LIN_SPEEDS,
    continuous and at 100 Hz; its stability boundaries (``bikebot eigs``'s
    ``stable_above_mps``); the open loop's pendulum pair and J_t."""
    from bikebot_drake.analysis import eigs
    from bikebot_drake.params import BikebotParams
    from bikebot_drake.plant import equations as eq

    out = {}
    for kind, period in (("c", None), ("s", 0.01)):
        for v in LIN_SPEEDS:
            ev = [
                complex(re, im)
                for re, im in eigs.linearization_record(speed=v, controller="C", period=period)["eigenvalues"]
            ]
            out[f"roll_re_{kind}_{v:g}"] = max(ev, key=lambda z: abs(z.imag)).real
    sweep = eigs.eig_sweep(np.arange(0.2, 4.0 + 1e-9, 0.1), loops=(("C", "C", None),))
    out["bound_c"] = sweep.boundaries["C"]["continuous"]
    out["bound_s"] = sweep.boundaries["C"]["sampled"]
    ev = [
        complex(re, im)
        for re, im in eigs.linearization_record(speed=1.0, controller="open", period=None)["eigenvalues"]
    ]
    out["open_neg"] = min(z.real for z in ev)
    out["J_t"] = float(eq.roll_inertia(BikebotParams(), 0.0))
    return out


def theorem1() -> dict:
    """Appendix B's constants for b = (3, 6, 10) and the two impulse-response L1 norms."""
    from bikebot_drake.analysis import theorem1 as th
    from bikebot_drake.controllers.eic_laws import EicGains

    g = EicGains()
    c = th.constants(g)
    v0 = th.decay_rate(c, 0.0)
    return {
        "lambda_1": c.lambda_1,
        "lambda_2": c.lambda_2,
        "lambda_r": c.lambda_2 / c.lambda_1,
        "k1_max": c.lambda_1 / (2 * c.lambda_2**2),
        "v0": v0,
        "tau0": 1 / v0,
        "bound_derived": th.ultimate_bound(c, 1.0, 0.0, "derived"),
        "bound_paper": th.ultimate_bound(c, 1.0, 0.0, "paper"),
        "h1_track": th.impulse_l1_norm((g.b0, g.b1, g.b2)),
        "h1_roll": th.impulse_l1_norm((g.a0, g.a1)),
    }


def _sim(*args):
    return Measurement("bikebot simulate " + " ".join(args), functools.partial(simulate, *args))


F8 = ("--scenario", "figure8", "--radius", "4", "--duration", "24")

MEASUREMENTS: dict[str, Measurement] = {
    "orbit_feasibility": Measurement("bikebot orbit-feasibility", orbit_feasibility_cli),
    "orbit_paper_inertia": Measurement(
        'orbit_requirements / max_orbit_amplitude / momentum_for_orbit with OrbitGains(inertia="paper")',
        orbit_feasibility_paper_inertia,
    ),
    "stationary_table1": _sim("--scenario", "stationary", "--duration", "30"),
    "switching_table1": _sim("--scenario", "switching", "--speed", "2"),
    "stationary_orbit08": _sim(
        "--scenario",
        "stationary",
        "--duration",
        "40",
        "--set",
        "orbit_amplitude_deg=0.8",
        "--roll0-deg",
        "-0.6",
    ),
    "stationary_2973": _sim("--scenario", "stationary", "--duration", "40", "--set", "omega_s=297.3"),
    "stationary_2x": _sim("--scenario", "stationary", "--duration", "40", "--set", "omega_s=314.16"),
    "stationary_2x_continuous": _sim(
        "--scenario", "stationary", "--duration", "40", "--set", "omega_s=314.16", "--period", "none"
    ),
    "stationary_2x_kappa1": _sim(
        "--scenario",
        "stationary",
        "--duration",
        "40",
        "--set",
        "omega_s=314.16",
        "--set",
        "kappa_1=1",
        "--set",
        "kappa_2=1",
    ),  # fmt: skip
    "switching_2x": _sim("--scenario", "switching", "--speed", "2", "--set", "omega_s=314.16"),
    "switching_speeds": Measurement("analysis/switching_speeds.py: v2_against_ratio", switching_speeds),
    "bem_jump": Measurement("2 atan(v^2 / (g R)), R = 4 m", bem_jump),
    "linearization": Measurement(
        "bikebot linearize --speed V --controller C [--period 0.01]; bikebot eigs --speeds 0.2:4:0.1",
        linearization,
    ),
    "theorem1": Measurement("analysis/theorem1.py: constants, ultimate_bound, impulse_l1_norm", theorem1),
    "f8_v26": _sim(*F8, "--speed", "2.6"),
    "f8_v23": _sim(*F8, "--speed", "2.3"),
    "f8_v24": _sim(*F8, "--speed", "2.4"),
    "f8_v25": _sim(*F8, "--speed", "2.5"),
    "f8_v26_pf": _sim(
        "--scenario", "figure8", "--radius", "4", "--speed", "2.6", "--path-following", "--duration", "60"
    ),
}

# -- the registry -------------------------------------------------------------

_T2 = "2 deg of the roll or pivot is read off a run; the doc quotes whole degrees"
_EVENT = "an event time of a deterministic run, quoted to 10 ms (the 100 Hz control period)"

REGISTRY: list = [
    # docs/gyro.md
    Quote("docs/gyro.md", "flywheel momentum I_z omega_s = 5.655 N m s", "orbit_feasibility", ("H",)),
    Quote("docs/gyro.md", "largest holdable roll amplitude: 1.057 deg", "orbit_feasibility", ("A_max_deg",)),
    Quote(
        "docs/gyro.md",
        "orbit of 2 deg: NOT feasible (needs |sin phi_w| up to 1.84",
        "orbit_feasibility",
        (None, "sin_pivot_max"),
    ),
    Quote(
        "docs/gyro.md",
        "momentum needed for 2 deg within Eq. (21): 10.70 N m s (1.89 x this flywheel; omega_s = 2838 rpm",
        "orbit_feasibility",
        (None, None, "H_need", "H_ratio", "rpm_need"),
    ),
    Quote(
        "docs/gyro.md",
        "momentum for the pivot swing of +-50 deg that Sec. 4.2 reports at this orbit: 13.60 N m s",
        "orbit_feasibility",
        (None, None, "H50"),
    ),
    Quote(
        "docs/gyro.md",
        "Eq. 29) they are 1.11 deg, 10.2 N m s and 12.8 N m s",
        "orbit_paper_inertia",
        (None, "A_max_deg", "H_need", "H50"),
    ),
    Quote(
        "docs/gyro.md", "the bike **falls** at t = 1.54 s", "stationary_table1", ("fell_at_s",), 0.005, _EVENT
    ),
    Quote(
        "docs/gyro.md",
        "falls the same way, at 1.54 s, before the bike starts to move",
        "switching_table1",
        ("fell_at_s",),
        0.005,
        _EVENT,
    ),  # fmt: skip
    Quote(
        "docs/gyro.md",
        "Over the last 10 s the roll amplitude is 0.80 deg, |E - E_d| / E_d is 0.001, "
        "and the pivot reaches 65 deg",
        "stationary_orbit08",
        (None, "orbit_amplitude_deg", "orbit_energy_error", "pivot_max_deg"),
        "digits",
    ),
    Quote("docs/gyro.md", "**falls at 13.95 s**", "stationary_2973", ("fell_at_s",), 0.005, _EVENT),
    Quote(
        "docs/gyro.md",
        "The roll amplitude is 2.00 deg (2 deg requested)",
        "stationary_2x",
        ("orbit_amplitude_deg", None),
    ),
    Quote(
        "docs/gyro.md", "It peaks at 69 deg in the first swing", "stationary_2x", ("pivot_max_deg",), 1.0, _T2
    ),
    Quote(
        "docs/gyro.md",
        "With `--period none` (continuous laws, pivot servo): amplitude 2.00 deg, |E - E_d| / E_d of 0.0001",
        "stationary_2x_continuous",
        ("orbit_amplitude_deg", "orbit_energy_error"),
    ),
    Quote(
        "docs/gyro.md",
        "stays near the release energy: amplitude 1.25 deg and |E - E_d| / E_d of 0.61",
        "stationary_2x_kappa1",
        ("orbit_amplitude_deg", "orbit_energy_error"),
    ),
    Quote(
        "docs/gyro.md",
        "It switches stationary -> moving at t = 18.29 s (1.21 m/s), "
        "moving -> transition at 37.37 s (1.90 m/s), and transition -> stationary at 42.37 s",
        "switching_2x",
        ("switch0_t", "switch0_v", "switch1_t", "switch1_v", "switch2_t"),
        0.005,
        _EVENT + "; speeds to the 0.01 m/s shown",
    ),
    Quote(
        "docs/gyro.md",
        "The position error after 10 s stays below 0.149 m",
        "switching_2x",
        (None, "position_error_max_m"),
    ),
    Quote(
        "docs/gyro.md",
        "The pivot swings up to 69 deg, within Eq. (21)",
        "switching_2x",
        ("pivot_max_deg", None),
        1.0,
        _T2,
    ),
    Quote(
        "docs/gyro.md",
        "(amplitude 1.96 deg). The pumping is slow to start",
        "switching_2x",
        ("orbit_amplitude_deg",),
    ),
    Quote(
        "docs/gyro.md",
        "last 10 s, |E - E_d| / E_d is still 0.28",
        "switching_2x",
        (None, "orbit_energy_error"),
    ),
    Excluded(
        "docs/gyro.md",
        "bikebot compare --scenario all --seeds 10 --duration 40 --speed 2.1 --sensors paper",
        "the C against C-bar table: 100 runs of 40 s; re-measure with its command",
    ),
    # docs/roa.md
    Quote(
        "docs/roa.md",
        "the gyro's capacity I_z omega_s u_w^max = 33.9 N m. R = 1",
        "switching_speeds",
        ("capacity_Nm", None),
    ),
    Quote("docs/roa.md", "1.899 m/s is where tau_s", "switching_speeds", ("v2_20deg",)),
    Quote(
        "docs/roa.md",
        "below half the gyro's sets R = 0.5 and gets 1.39 m/s",
        "switching_speeds",
        (None, "v2_20deg_R05"),
    ),
    *(
        Quote(
            "docs/roa.md",
            row,
            "switching_speeds",
            (None, *(f"v2_{d}deg_R{r:g}" for r in RATIOS)),
        )
        for d, row in (
            (5, "| 5 deg | 1.93 | 2.69 | 3.27 | 3.76 | 4.60 | - | - | - |"),
            (10, "| 10 deg | 1.41 | 1.93 | 2.33 | 2.68 | 3.26 | 3.75 | 4.58 | - |"),
            (20, "| 20 deg | 1.05 | 1.39 | 1.66 | 1.90 | 2.30 | 2.64 | 3.21 | 3.69 |"),
            (30, "| 30 deg | 0.89 | 1.15 | 1.36 | 1.54 | 1.85 | 2.12 | 2.57 | 2.95 |"),
            (40, "| 40 deg | 0.79 | 0.99 | 1.16 | 1.31 | 1.56 | 1.78 | 2.15 | 2.46 |"),
        )
    ),
    Excluded(
        "docs/roa.md",
        "bikebot roa --speeds 0.2:3.2:0.2 --grid 41 --horizon 10 --jobs 2 --out out/roa --json out/roa.json",
        "the region table and v1*: a RoA batch over 16 speeds on a 41 x 41 grid (tens of minutes here)",
    ),
    Excluded(
        "docs/roa.md",
        "Measured once on every point of 21 x 21 grids with a 3 s horizon",
        "the batch-against-Drake table: 9.4 min of Drake runs",
    ),
    # docs/tracking.md
    Excluded(
        "docs/tracking.md",
        "`bikebot study --out out/tracking_study` (resumable; it took 49 min here",
        "the study's table (Fig. 7): 120 runs of 60 s (5 paths x 3 speeds x 4 seeds x 2 sensor sets), "
        "49 min here; its own command re-measures it (resumable)",
    ),
    Quote(
        "docs/tracking.md",
        "falls at 10.69 s, 1.0 s after the first curvature step (9.67 s)",
        "f8_v26",
        ("fell_at_s", None, None),
        0.005,
        _EVENT,
    ),
    Quote(
        "docs/tracking.md",
        "24 s without a fall / falls at 22.93 s (second step) / 11.78 s / 11.19 s",
        "f8_v23",
        (None, "fell_at_s", None, None),
        0.005,
        _EVENT,
    ),
    Quote(
        "docs/tracking.md", "22.93 s (second step) / 11.78 s /", "f8_v24", (None, "fell_at_s"), 0.005, _EVENT
    ),
    Quote("docs/tracking.md", "/ 11.78 s / 11.19 s |", "f8_v25", (None, "fell_at_s"), 0.005, _EVENT),
    Quote(
        "docs/tracking.md",
        "(2 atan(v^2 / (g R)) = 19.6 deg of steady lean at 2.6 m/s, 12.8 deg at 2.1 m/s",
        "bem_jump",
        (None, "lean_jump_v2.6", None, "lean_jump_v2.1", None),
    ),
    Quote("docs/tracking.md", "reverse by 19.6 deg at the step", "bem_jump", ("lean_jump_v2.6",)),
    Quote(
        "docs/tracking.md",
        "| ideal, 0 (the command above) | 60 s, no fall | 0.630 / 1.496 | 4.01 | 0.643 | 37.0 % |",
        "f8_v26_pf",
        (
            None,
            None,
            "position_error_mean_m",
            "position_error_max_m",
            "time_lost_s",
            "progress_rate_min",
            "progress_slowed_fraction_pct",
        ),
    ),
]


_LIN_ROW = "an eigenvalue of a linearization (the doc rounds to the digits shown)"
REGISTRY += [
    Quote(
        "docs/linearization.md",
        "At every speed the eigenvalues are **+-3.697 1/s** plus 7 zeros",
        "linearization",
        ("open_neg", None, None),
    ),
    Quote("docs/linearization.md", "I_z / 2 = 23.41 kg m^2", "linearization", (None, "J_t")),
    Quote(
        "docs/linearization.md",
        "| continuous (1/s) | **+0.40** | **+0.06** | -0.58 | -2.21 | -3.18 "
        "| -6.18 | -6.91 | -8.22 | -7.74 | -5.66 |",
        "linearization",
        (None, *(f"roll_re_c_{v:g}" for v in LIN_SPEEDS)),
        "digits",
        _LIN_ROW,
    ),
    Quote(
        "docs/linearization.md",
        "| 100 Hz (1/s) | **+0.86** | **+0.52** | -0.10 | -1.78 | -2.81 "
        "| -6.26 | -7.19 | -9.00 | -8.11 | -5.73 |",
        "linearization",
        (None, None, *(f"roll_re_s_{v:g}" for v in LIN_SPEEDS)),
        "digits",
        _LIN_ROW,
    ),
    Quote(
        "docs/linearization.md",
        "**C is linearly unstable below 0.609 m/s in continuous time, and below 0.684 m/s at 100 Hz.**",
        "linearization",
        ("bound_c", "bound_s", None),
        0.0015,
        "a bisection to 1 mm/s, quoted to 1 mm/s",
    ),
    Quote(
        "docs/theorem1.md",
        "| lambda_1, lambda_2 | 0.05288 s, 5.599 s |",
        "theorem1",
        ("lambda_1", "lambda_2"),
    ),
    Quote("docs/theorem1.md", "| lambda_r | 105.9 |", "theorem1", ("lambda_r",)),
    Quote(
        "docs/theorem1.md",
        "| k1_max = lambda_1 / (2 lambda_2^2) | 8.43e-4 1/s^3 |",
        "theorem1",
        (None, "k1_max", None),
        "0.06%",
        "three significant digits (half a unit of the last: 0.06 % of 8.43)",
    ),
    Quote(
        "docs/theorem1.md",
        "| v at k1 = 0 | 0.0893 1/s (a time constant of 11.2 s) |",
        "theorem1",
        (None, "v0", None, "tau0"),
    ),
    Quote(
        "docs/theorem1.md",
        "ultimate bound per unit of k0, derived reading (below) | 1186 m per m/s^3 |",
        "theorem1",
        ("bound_derived",),
    ),
    Quote(
        "docs/theorem1.md",
        "ultimate bound per unit of k0, (B3) as printed | 2.51e5 m per m/s^3 |",
        "theorem1",
        ("bound_paper",),
        "0.2%",
        "three significant digits (half a unit of the last: 0.2 % of 2.51)",
    ),
    Quote(
        "docs/theorem1.md",
        "with ||h||_1 = 0.439 s^3 for b = (3, 6, 10)",
        "theorem1",
        ("h1_track", None, None, None),
    ),  # fmt: skip
    Quote("docs/theorem1.md", "(||h||_1 = 0.005559 s^2 for", "theorem1", ("h1_roll",)),
]

_RIDER = ("position_error_mean_m", "position_error_max_m", "roll_error_mean_deg", "roll_error_max_deg")
_TRUNK = ("trunk_error_mean_deg", "trunk_error_max_deg")
_FALL = (
    "a run that falls amplifies 1e-14 differences of arithmetic (docs/rider.md): "
    "1 % or the digits shown, whichever is larger"
)


def _rider_row(run, end_key, trunk=True, torque=True):
    keys = [f"{run}_{end_key}", *(f"{run}_{k}" for k in _RIDER)]
    keys += [f"{run}_{k}" for k in _TRUNK] if trunk else ["-"]
    keys += [f"{run}_trunk_torque_max_Nm" if torque else "-"]
    return keys


def _rows(prefix, keys):
    """keys with "-" (a "-" cell: the measurement has no such figure) mapped to a missing key."""
    return (*prefix, *(k if k != "-" else "__none__" for k in keys))


R3 = ("--scenario", "figure8", "--radius", "3", "--speed", "2.0")
R6 = ("--scenario", "figure8", "--radius", "6", "--speed", "2.1")
MEASUREMENTS.update(
    {
        "rider_r6_passive": Measurement(
            "bikebot simulate --model rider " + " ".join(R6) + " --trunk passive",
            functools.partial(simulate_rider, *R6, "--trunk", "passive"),
        ),
        "rider_r6_eic": Measurement(
            "bikebot simulate --model rider " + " ".join(R6) + " --trunk eic --no-compare",
            functools.partial(simulate_rider, *R6, "--trunk", "eic", "--no-compare"),
        ),
        "rider_r3_passive": Measurement(
            "bikebot simulate --model rider " + " ".join(R3) + " --trunk passive",
            functools.partial(simulate_rider, *R3, "--trunk", "passive"),
        ),
        "rider_r3_steer60": Measurement(
            "bikebot simulate --model rider "
            + " ".join(R3)
            + " --duration 20 --trunk passive --set steer_max=1.05",
            functools.partial(
                simulate_rider, *R3, "--duration", "20", "--trunk", "passive", "--set", "steer_max=1.05"
            ),
        ),
        "rider_r3_steer60_eic": Measurement(
            "bikebot simulate --model rider " + " ".join(R3) + " --duration 20 --trunk eic --no-compare "
            "--set steer_max=1.05",
            functools.partial(
                simulate_rider,
                *R3,
                "--duration",
                "20",
                "--trunk",
                "eic",
                "--no-compare",
                "--set",
                "steer_max=1.05",
            ),
        ),
    }
)
REGISTRY += [
    Quote(
        "docs/rider.md",
        "| R = 6 m, 2.1 m/s, rider, trunk passive | 60 s | 0.142 / 0.576 | 0.36 / 16.5 | 0.10 / 4.1 | 8.6 |",
        "rider_r6_passive",
        _rows((None, None), _rider_row("rider", "end_s")),
    ),
    Quote(
        "docs/rider.md",
        "| R = 6 m, 2.1 m/s, rider, trunk by Eq. (10) | 60 s "
        "| 0.144 / 0.581 | 0.34 / 16.3 | 0.04 / 2.5 | 37.8 |",
        "rider_r6_eic",
        _rows((None, None, None), _rider_row("rider", "end_s")),
    ),
    Quote(
        "docs/rider.md",
        "| R = 6 m, 2.1 m/s, riderless, C | 60 s | 0.134 / 0.537 | 0.22 / 13.9 | - | - |",
        "rider_r6_passive",
        _rows((None, None), _rider_row("riderless", "end_s", trunk=False, torque=False)),
    ),
    Quote(
        "docs/rider.md",
        "| R = 3 m, 2.0 m/s, rider, trunk passive | **fell at 10.36 s** "
        "| 0.846 / 1.090 | 6.5 / 13.1 | 1.9 / 3.4 | 11.1 |",
        "rider_r3_passive",
        _rows((None, None), _rider_row("rider", "fell_at_s")),
        ("digits", "1%"),
        _FALL,
    ),
    Quote(
        "docs/rider.md",
        "| R = 3 m, 2.0 m/s, riderless, C | **fell at 10.35 s** | 0.746 / 0.937 | 9.2 / 18.3 | - | - |",
        "rider_r3_passive",
        _rows((None, None), _rider_row("riderless", "fell_at_s", trunk=False, torque=False)),
        ("digits", "1%"),
        _FALL,
    ),
    Quote(
        "docs/rider.md",
        "| R = 3 m, 2.0 m/s, steer_max 60 deg, rider, passive "
        "| **fell at 10.47 s** | 0.796 / 0.852 | 28.0 / 41.4 "
        "| 0.8 / 2.4 | 6.6 |",
        "rider_r3_steer60",
        _rows((None, None, None), _rider_row("rider", "fell_at_s")),
        ("digits", "1%"),
        _FALL,
    ),
    Quote(
        "docs/rider.md",
        "| R = 3 m, 2.0 m/s, steer_max 60 deg, rider, trunk by Eq. (10) "
        "| **fell at 10.48 s** | 0.794 / 0.849 "
        "| 28.6 / 40.8 | 8.9 / 10.9 | - |",
        "rider_r3_steer60_eic",
        (None, None, None, None, *_rider_row("rider", "fell_at_s")[:-1], None),
        ("digits", "1%"),
        _FALL,
    ),
    Quote(
        "docs/rider.md",
        "| R = 3 m, 2.0 m/s, steer_max 60 deg, riderless, C | 20 s (run length) "
        "| 0.384 / 0.844 | 1.1 / 21.9 | - | - |",
        "rider_r3_steer60",
        _rows((None, None, None), _rider_row("riderless", "end_s", trunk=False, torque=False)),
    ),
]

REGISTRY += [
    Quote(
        "README.md",
        "**Table 1's flywheel can hold stationary roll orbits only up to 1.06 deg.**",
        "orbit_feasibility",
        (None, "A_max_deg"),
    ),
    Quote(
        "README.md",
        "needs about 10.7 N m s of flywheel momentum, against Table 1's 5.65.",
        "orbit_feasibility",
        ("H_need", None, "H"),
    ),
    Quote(
        "README.md",
        "Released at -1.2 deg with Table 1, the bike falls after 1.54 s.",
        "stationary_table1",
        (None, None, "fell_at_s"),
        0.005,
        _EVENT,
    ),
    Quote(
        "README.md",
        "within 10 s (mean |E - E_d| / E_d of 0.00065 over the last 10 s of 40)",
        "stationary_2x",
        (None, "orbit_energy_error", None, None),
    ),
    Quote(
        "README.md",
        "stationary -> moving -> stationary without falling, within 0.15 m.",
        "switching_2x",
        ("position_error_max_m",),
    ),
    Quote(
        "README.md",
        "The open loop is the inverted pendulum +-3.70 1/s at every speed.",
        "linearization",
        ("open_neg", None),
    ),
    Quote(
        "README.md",
        "C is linearly stable only above 0.609 m/s (0.684 m/s at 100 Hz).",
        "linearization",
        ("bound_c", "bound_s", None),
        0.0015,
        "a bisection to 1 mm/s, quoted to 1 mm/s",
    ),
    Excluded(
        "docs/performance.md",
        "| plant derivative called from Drake | 5.2 us | 60 us | 11.6x |",
        "timings: they move with the machine's load; benchmarks/bench_speed.py re-measures them "
        "against a baseline timed in the same run",
    ),
]

# -- docs/whipple.md, docs/gains.md, docs/equations.md, docs/distributed.md, README's demo ------------


def whipple_eigs() -> dict:
    """The weave and capsize speeds (``bikebot eigs --model whipple``'s
    ``stable_band``) of the benchmark and the bikebot set, and the servo's
    J_s (``steer_inertia``) and m_d (``drive_mass``)."""
    from bikebot_drake.analysis.whipple_eigs import stable_band
    from bikebot_drake.controllers.steer_servo import steer_inertia
    from bikebot_drake.plant.whipple import WhippleModel, benchmark, bikebot

    out = {}
    for name, wp in (("benchmark", benchmark()), ("bikebot", bikebot())):
        model = WhippleModel(wp)
        out[f"{name}_weave"], out[f"{name}_capsize"] = stable_band(model)
        out[f"{name}_J_s"] = steer_inertia(model)
        out[f"{name}_m_d"] = model.drive_mass()
    return out


def whipple_compare() -> dict:
    """``benchmarks/whipple_compare.py``'s table (``compare_whipple``, in this
    process, into a scratch store), flattened to ``LABEL:PLANT:METRIC``, plus
    per run ``fell_at_s`` and ``saturated_pct``."""
    from bikebot_drake.scenarios.whipple_compare import compare_whipple

    with tempfile.TemporaryDirectory(prefix="docs_figures_") as tmp:
        table = compare_whipple(out_dir=tmp, scheduler="in-process", announce=lambda *a, **k: None)
    out = {}
    for row in table["rows"]:
        for plant in ("kinematic", "whipple"):
            m = row.get(plant)
            if m is None:
                continue
            for k, v in m.items():
                out[f"{row['label']}:{plant}:{k}"] = v
            out[f"{row['label']}:{plant}:fell_at_s"] = m["sim_time_s"] if m["fell"] else None
            sat = m.get("steer_torque_saturated_fraction")
            out[f"{row['label']}:{plant}:saturated_pct"] = None if sat is None else 100 * sat
    return out


def gains_linearization() -> dict:
    """``bikebot gains --speed 2.1``'s eigenvalues (``linearize_line``): per
    gain set (``d`` defaults, ``p`` printed) and loop (``c`` continuous, ``s``
    100 Hz), ``{g}{l}_r{i}`` the real eigenvalues in ascending order,
    ``{g}{l}_p{i}_re``/``_im`` the complex pairs (imaginary part > 0) in
    ascending real part, ``{g}{l}_zmax`` the largest |z| of the sampled loop."""
    from bikebot_drake.analysis.linearization import linearize_line
    from bikebot_drake.controllers import EicGains
    from bikebot_drake.params import BikebotParams

    out = {}
    for g, gains in (("d", EicGains()), ("p", EicGains.paper())):
        for loop, period in (("c", None), ("s", 0.01)):
            lin = linearize_line(BikebotParams(), gains, speed=2.1, period=period)
            ev = np.asarray(lin.eigenvalues)
            reals = sorted(float(z.real) for z in ev if abs(z.imag) < 1e-9)
            pairs = sorted((float(z.real), float(z.imag)) for z in ev if z.imag >= 1e-9)
            for i, r in enumerate(reals):
                out[f"{g}{loop}_r{i}"] = r
            for i, (re_, im) in enumerate(pairs):
                out[f"{g}{loop}_p{i}_re"], out[f"{g}{loop}_p{i}_im"] = re_, im
            if lin.z_eigenvalues is not None:
                out[f"{g}{loop}_zmax"] = float(np.max(np.abs(lin.z_eigenvalues)))
    return out


def steering_torque_zero() -> dict:
    """The speed (m/s) where ``steering_torque`` changes sign (Table 1, 10 deg
    steer, upright), found by bisection on the function itself."""
    from scipy.optimize import brentq

    from bikebot_drake.params import BikebotParams
    from bikebot_drake.plant import equations as eq

    p = BikebotParams()
    return {"v_zero": brentq(lambda v: float(eq.steering_torque(p, v, math.radians(10.0), 0.0)), 0.1, 2.0)}


def demo() -> dict:
    """``bikebot demo --out TMP``: its flywheel line and summary, parsed, and
    its open-loop fall (``open_loop_fall.json``)."""
    with tempfile.TemporaryDirectory(prefix="docs_figures_") as tmp:
        proc = _cli("demo", "--out", tmp)
        if proc.returncode != 0:
            raise RuntimeError(f"bikebot demo exited {proc.returncode}: {proc.stderr.strip()}")
        fall = json.loads((Path(tmp) / "open_loop_fall.json").read_text())["metrics"]
    return parse_demo(proc.stdout, fall)


def parse_demo(text: str, fall: dict | None = None) -> dict:
    """The figures of ``bikebot demo``'s output ``text`` (its flywheel line and
    summary) and, given, of its ``open_loop_fall.json`` metrics ``fall``.
    Line breaks count as spaces (the README shows the summary wrapped)."""
    text = _norm(text)
    pick = lambda pattern: float(re.search(pattern, text).group(1))  # noqa: E731
    out = {
        "omega_s": pick(r"flywheel at ([\d.]+) rad/s"),
        "H": pick(r"rad/s \(([\d.]+) N m s;"),
        "H_need": pick(r"the 2 deg orbit needs ([\d.]+)\)"),
        "moving_error_max_m": pick(r"moving-phase position error max ([\d.]+) m"),
        "pivot_max_deg": pick(r"pivot max ([\d.]+) deg"),
        "f8_mean_m": pick(r"under C-bar: [^;]*; position error mean ([\d.]+) m"),
        "f8_max_m": pick(r"under C-bar: .*, max ([\d.]+) m after"),
    }
    if fall is not None:
        out["fall_time_s"] = fall["fall_time_s"]
        out["predicted_fall_time_s"] = fall["predicted_fall_time_s"]
        out["lam_neg"] = -fall["roll_eigenvalue_per_s"]
    switches = re.findall(r"(\w+)->(\w+) at ([\d.]+) s \(([\d.]+) m/s\)", text)
    for i, (_, _, t, v) in enumerate(switches):
        out[f"switch{i}_t"], out[f"switch{i}_v"] = float(t), float(v)
    return out


def gyro_linearization() -> dict:
    """``bikebot linearize --speed 0 --controller gyro [--period 0.01]``: the
    upright regulation (amplitude 0), its modes, its growth at 100 Hz with and
    without ``predict_lag``, and the same with centering 0.3 1/s and with the
    paper's kappa_1 = kappa_2 = 1."""
    from bikebot_drake.analysis.linearization import linearize_line
    from bikebot_drake.controllers.gyro_laws import OrbitGains

    up = OrbitGains(amplitude=0.0)
    lin = lambda orbit=up, **kw: linearize_line(speed=0.0, controller="gyro", orbit=orbit, **kw)  # noqa: E731
    c = lin(period=None)
    ev = np.asarray(c.eigenvalues)
    reals = sorted(float(z.real) for z in ev if abs(z.imag) < 1e-9 and z.real < -1e-9)
    lag = lin(period=0.01)
    k1 = OrbitGains(amplitude=0.0, kappa_1=1.0, kappa_2=1.0)
    return {
        "pair_im_neg": -float(np.max(np.abs(ev.imag))),
        "centering": reals[-2],  # -3 1/s; reals[-1] is the steering return, -2 1/s
        "steering_return": reals[-1],
        "growth_nolag": lin(period=0.01, predict_lag=False).max_growth,
        "growth_nolag_c03": lin(
            OrbitGains(amplitude=0.0, centering_rate=0.3), period=0.01, predict_lag=False
        ).max_growth,
        "decay_lag": -lag.max_growth,
        "A_d_rows": lag.A_d.shape[0],
        "A_d_cols": lag.A_d.shape[1],
        "k1_centering": float(np.min(np.asarray(lin(k1, period=None).eigenvalues).real)),
        "k1_zmax": float(np.max(np.abs(lin(k1, period=0.01).z_eigenvalues))),
    }


MEASUREMENTS.update(
    {
        "gyro_linearization": Measurement(
            "bikebot linearize --speed 0 --controller gyro [--period 0.01] (linearize_line, upright)",
            gyro_linearization,
        ),
        "whipple_eigs": Measurement(
            "bikebot eigs --model whipple --bicycle {benchmark,bikebot} (stable_band); "
            "steer_servo.steer_inertia, WhippleModel.drive_mass",
            whipple_eigs,
        ),
        "whipple_compare": Measurement(
            "PYTHONPATH=. python benchmarks/whipple_compare.py (compare_whipple, in-process)", whipple_compare
        ),
        "gains": Measurement("bikebot gains --speed 2.1 (linearize_line)", gains_linearization),
        "line_printed_gains": _sim("--scenario", "line", "--set", "a0=25", "--set", "a1=180"),
        "steering_torque_zero": Measurement("equations.steering_torque = 0 (brentq)", steering_torque_zero),
        "demo": Measurement("bikebot demo --out TMP", demo),
        "f8_paper_sensors": _sim("--scenario", "figure8", "--sensors", "paper"),
        "stationary_paper_seed1_15": _sim(
            "--scenario",
            "stationary",
            "--sensors",
            "paper",
            "--seed",
            "1",
            "--set",
            "omega_s=314.16",
            "--set",
            "orbit_amplitude_deg=1.5",
            "--duration",
            "30",
        ),
        "switching_2x_v21": _sim("--scenario", "switching", "--speed", "2.1", "--set", "omega_s=314.16"),
        "switching_2x_return": _sim(
            "--scenario",
            "switching",
            "--speed",
            "2",
            "--set",
            "omega_s=314.16",
            "--set",
            "switch.transition_steer=return",
        ),
        "circle6_ideal_30": _sim(
            "--scenario",
            "circle",
            "--radius",
            "6",
            "--speed",
            "2.1",
            "--duration",
            "30",
            "--sensors",
            "ideal",
        ),
    }
)

_W = ("pos_mean", "pos_max", "roll", "steer", "tmax", "tpeak", "tdemand", "sat", "servo", "rear")
_W_KEYS = {
    "pos_mean": "position_error_mean_m",
    "pos_max": "position_error_max_m",
    "roll": "roll_error_max_deg",
    "steer": "steer_max_deg",
    "tmax": "steer_torque_max_Nm",
    "tpeak": "steer_torque_peak_Nm",
    "tdemand": "steer_torque_demand_peak_Nm",
    "sat": "steer_torque_saturated_fraction",
    "servo": "steer_servo_error_max_deg",
    "rear": "rear_torque_max_Nm",
}


def _wk(label, plant, *names):
    """Keys of whipple_compare: ``label:plant:METRIC`` for each short name (or metric name)."""
    return tuple(f"{label}:{plant}:{_W_KEYS.get(n, n)}" for n in names)


def _whipple_row(label, plant, cells):
    """The row ``| label | plant | no | cells |`` of whipple.md's main table.
    A kinematic row quotes four figures and "-" for the servo's three."""
    names = _W if plant == "whipple" else (*_W[:4], *_W[7:])
    skip = (None,) * len(NUMBER.findall(label))
    return Quote(
        "docs/whipple.md",
        f"| {label} | {plant} | no | {cells} |",
        "whipple_compare",
        (*skip, *_wk(label, plant, *names)),
    )


def _bandwidth_row(bandwidth, cells, fell=False):
    label = "circle C" if bandwidth == 40 else f"circle C, servo {bandwidth} rad/s"
    names = (
        ("fell_at_s", "roll", "tdemand", "servo")
        if fell
        else ("pos_mean", "pos_max", "roll", "tmax", "tdemand", "servo")
    )
    return Quote(
        "docs/whipple.md",
        f"| {bandwidth} | {cells} |",
        "whipple_compare",
        (None, *_wk(label, "whipple", *names)),
    )


_WROWS = {
    "line C": ("0.024 / 0.057 | 0.00 | 0.6 | - / - / - | - | - | -",
               "0.025 / 0.058 | 0.00 | 0.6 | 0.03 / 20.0 / 95.7 | 0.000 | 0.01 | 0.02"),
    "circle C": ("0.025 / 0.059 | 0.00 | 11.7 | - / - / - | - | - | -",
                 "0.059 / 0.078 | 0.04 | 11.7 | 0.58 / 20.0 / 95.7 | 0.000 | 0.11 | 0.89"),
    "figure8 C": ("0.136 / 0.537 | 13.95 | 40.0 | - / - / - | - | - | -",
                  "0.180 / 0.550 | 13.21 | 42.0 | 20.00 / 20.0 / 125.7 | 0.013 | 15.77 | 10.67"),
    "figure8 Cbar": ("0.125 / 0.496 | 13.94 | 40.0 | - / - / - | - | - | -",
                     "0.178 / 0.548 | 13.18 | 42.1 | 20.00 / 20.0 / 130.9 | 0.014 | 16.76 | 10.73"),
    "stationary": ("0.000 / 0.000 | 2.00 | 0.0 | - / - / - | - | - | -",
                   "0.000 / 0.000 | 2.02 | 0.1 | 0.70 / 0.7 / 0.7 | 0.000 | 0.13 | 0.00"),
    "switching Cbar": ("0.005 / 0.062 | 6.84 | 24.5 | - / - / - | - | - | -",
                       "0.005 / 0.058 | 3.88 | 14.4 | 20.00 / 20.0 / 95.1 | 0.001 | 7.75 | 13.40"),
    "circle C 1 m/s": ("0.025 / 0.058 | 0.01 | 14.4 | - / - / - | - | - | -",
                       "0.047 / 0.063 | 0.21 | 13.9 | 17.91 / 20.0 / 95.7 | 0.000 | 0.84 | 0.43"),
    "circle C 3.5 m/s": ("0.026 / 0.062 | 0.00 | 10.9 | - / - / - | - | - | -",
                         "0.243 / 0.274 | 0.03 | 10.9 | 0.37 / 20.0 / 95.7 | 0.000 | 0.07 | 1.16"),
    "circle C 5 m/s": ("0.029 / 0.066 | 0.00 | 10.3 | - / - / - | - | - | -",
                       "0.373 / 0.452 | 0.26 | 10.7 | 0.17 / 20.0 / 86.8 | 0.000 | 0.03 | 1.84"),
}  # fmt: skip

_C = "circle C"
_F8, _F8B, _ST, _SW = "figure8 C", "figure8 Cbar", "stationary", "switching Cbar"
_V1, _V35, _V5 = "circle C 1 m/s", "circle C 3.5 m/s", "circle C 5 m/s"
_BW = lambda b: f"circle C, servo {b} rad/s"  # noqa: E731
_TIMING = "a timing on the shared, loaded 2-core machine: it moves with the load"

REGISTRY += [
    # docs/gyro.md: the noise section's single runs
    Quote(
        "docs/gyro.md",
        "+-44 deg and 1.3 rad/s^2 and holds (with the noise its pivot still reaches 68 deg, seed 1)",
        "stationary_paper_seed1_15",
        (None, None, "pivot_max_deg", None),
        1.0,
        _T2,
    ),
    Quote(
        "docs/gyro.md",
        "(18.29 / 37.37 / 42.37 s at 2 m/s,",
        "switching_2x",
        ("switch0_t", "switch1_t", "switch2_t", None),
        0.005,
        _EVENT,
    ),
    Quote(
        "docs/gyro.md",
        "18.21 / 37.66 / 42.66 s at 2.1 m/s)",
        "switching_2x_v21",
        ("switch0_t", "switch1_t", "switch2_t", None),
        0.005,
        _EVENT,
    ),
    Quote(
        "docs/gyro.md",
        "the second stationary phase reaches 1.79 deg, |E - E_d| / E_d 0.45,",
        "switching_2x_return",
        ("orbit_amplitude_deg", "orbit_energy_error"),
    ),
    Quote(
        "docs/gyro.md",
        "against 1.96 deg and 0.28 above)",
        "switching_2x",
        ("orbit_amplitude_deg", "orbit_energy_error"),
    ),
    Excluded(
        "docs/gyro.md",
        "| stationary | 2 deg (default) | - | 7 | 0.53-0.98 |",
        "the falls under paper-like sensors: 7 settings x 8 seeds of 30-57 s, a campaign (its config is in "
        "the doc); tests/test_gyro_noise.py runs the fast versions",
    ),
    # docs/rider.md: the prose on the table's runs
    Quote(
        "docs/rider.md",
        "mean |phi_b - phi_b^e| 0.36 deg, mean |phi_h - phi_h^e| 0.10 deg (passive trunk)",
        "rider_r6_passive",
        ("rider_roll_error_mean_deg", "rider_trunk_error_mean_deg"),
    ),
    Quote(
        "docs/rider.md",
        "0.04 deg (trunk by Eq. 10). The maxima",
        "rider_r6_eic",
        ("rider_trunk_error_mean_deg", None),
    ),
    Quote(
        "docs/rider.md",
        "(0.142 against 0.134 m mean)",
        "rider_r6_passive",
        ("rider_position_error_mean_m", "riderless_position_error_mean_m"),
    ),
    Quote(
        "docs/rider.md",
        "the bike falls at 10.35 s in both models",
        "rider_r3_passive",
        ("riderless_fell_at_s",),
        ("digits", "1%"),
        _FALL,
    ),
    Quote(
        "docs/rider.md",
        "(20 s, mean error 0.384 m) but the bike with rider still falls at 10.47 s (10.48 s",
        "rider_r3_steer60",
        (None, "riderless_position_error_mean_m", "rider_fell_at_s", None),
        ("digits", "1%"),
        _FALL,
    ),
    # docs/theorem1.md: the one circle run
    Quote(
        "docs/theorem1.md",
        "the L1 bound on the roll error is 0.0013 deg against a measured 0.00075 deg",
        "circle6_ideal_30",
        ("theorem1_roll_bound_deg", "theorem1_roll_error_sup_deg"),
    ),
    Quote(
        "docs/theorem1.md",
        "an L1 bound of 0.028 m against a measured 0.027 m",
        "circle6_ideal_30",
        ("theorem1_l1_bound_m", "theorem1_measured_sup_m"),
    ),
    Quote(
        "docs/theorem1.md",
        "Theorem 1's derived bound of 3.8 m, and 749 m for (B3) as printed",
        "circle6_ideal_30",
        (None, "theorem1_bound_m", "theorem1_bound_paper_m"),
    ),
    Excluded(
        "docs/theorem1.md",
        "bikebot compare --scenario all --seeds 10 --duration 40 --speed 2.1 --sensors paper "
        "--out out/compare",
        "the table of bounds against the runs: 100 runs of 40 s (docs/gyro.md's comparison); "
        "its own command re-measures it",
    ),
    # docs/linearization.md: the gyro's upright regulation
    Quote(
        "docs/linearization.md", "**-3 1/s, the pivot centering**", "gyro_linearization", ("centering", None)
    ),
    Quote(
        "docs/linearization.md",
        "-2 1/s, the steering return",
        "gyro_linearization",
        ("steering_return", None),
    ),
    Quote("docs/linearization.md", "a **marginal pair +-1.181j**", "gyro_linearization", ("pair_im_neg",)),
    Quote(
        "docs/linearization.md",
        "the pair grows at **+0.0052 1/s** (+0.035 1/s with the orbit's slower centering of 0.3 1/s)",
        "gyro_linearization",
        ("growth_nolag", None, "growth_nolag_c03", None, None, None),
    ),
    Quote(
        "docs/linearization.md",
        "the pair decays at 1.3e-4 1/s",
        "gyro_linearization",
        ("decay_lag", None),
        "4%",
        "two significant digits (half a unit of the last: 4 % of 1.3)",
    ),
    Quote("docs/linearization.md", "(A_d is 10 x 10)", "gyro_linearization", ("A_d_rows", "A_d_cols")),
    Quote(
        "docs/linearization.md",
        "is -1059 1/s, and at 100 Hz the loop is unstable, with |z| = 15.2",
        "gyro_linearization",
        ("k1_centering", None, None, "k1_zmax"),
    ),
    # docs/whipple.md
    Quote(
        "docs/whipple.md",
        "| weave speed | 4.29238253634111 m/s | 4.292382536341098 |",
        "whipple_eigs",
        (None, "benchmark_weave"),
        1e-12,
        "Brent's method to 1e-13 m/s on a linearization; the doc shows all 16 digits",
    ),
    Quote(
        "docs/whipple.md",
        "| capsize speed | 6.02426201538837 m/s | 6.0242620153883655 |",
        "whipple_eigs",
        (None, "benchmark_capsize"),
        1e-12,
        "Brent's method to 1e-13 m/s on a linearization; the doc shows all 16 digits",
    ),
    Quote(
        "docs/whipple.md",
        "self-stable between 5.2437 and 6.5600 m/s",
        "whipple_eigs",
        ("bikebot_weave", "bikebot_capsize"),
    ),
    Quote(
        "docs/whipple.md",
        "(0.199 kg m^2 for the bikebot set; 0.2978 for the benchmark",
        "whipple_eigs",
        ("bikebot_J_s", "benchmark_J_s"),
    ),
    Quote("docs/whipple.md", "(55.67 kg for the bikebot set;", "whipple_eigs", ("bikebot_m_d",)),
    Excluded(
        "docs/whipple.md",
        "| circle C | 11.39 s | 7.27 s | 0.68 s | 0.14 s | 16.8 | 1.57 | 4.8 |",
        _TIMING + " (CPU times and their ratios); benchmarks/whipple_speed.py re-measures them",
    ),
    Excluded(
        "docs/whipple.md",
        "The switching scenario (57 s) now costs about 13-14 s of CPU",
        _TIMING,
    ),
    *(
        _whipple_row(label, plant, cells[i])
        for label, cells in _WROWS.items()
        for i, plant in enumerate(("kinematic", "whipple"))
    ),  # fmt: skip
    _bandwidth_row(2, "fell at 2.11 s | - / - | - | - / 4.8 | -", fell=True),
    _bandwidth_row(3, "fell at 3.93 s | - / - | - | - / 7.2 | -", fell=True),
    _bandwidth_row(5, "no | 0.059 / 0.080 | 0.04 | 0.58 / 12.0 | 6.83"),
    _bandwidth_row(10, "no | 0.059 / 0.079 | 0.04 | 0.58 / 23.9 | 1.70"),
    _bandwidth_row(20, "no | 0.059 / 0.078 | 0.04 | 0.58 / 47.9 | 0.42"),
    _bandwidth_row(40, "no | 0.059 / 0.078 | 0.04 | 0.58 / 95.7 | 0.11"),
    _bandwidth_row(80, "no | 0.059 / 0.078 | 0.04 | 0.58 / 244.4 | 0.03"),
    Quote(
        "docs/whipple.md",
        "the two plants agree (mean error 0.024 against 0.025 m). The steer torque after the transient "
        "is 0.03 N m",
        "whipple_compare",
        (*_wk("line C", "kinematic", "pos_mean"), *_wk("line C", "whipple", "pos_mean", "tmax")),
    ),
    Quote(
        "docs/whipple.md",
        'the PD demand is 96 N m (126-131 N m on the "8")',
        "whipple_compare",
        (
            *_wk("line C", "whipple", "tdemand"),
            *_wk(_F8, "whipple", "tdemand"),
            *_wk(_F8B, "whipple", "tdemand"),
            None,
        ),
    ),
    Quote(
        "docs/whipple.md",
        "extra offset (mean 0.059 against 0.025 m). The roll follows the laws' target to 0.04 deg",
        "whipple_compare",
        (*_wk(_C, "whipple", "pos_mean"), *_wk(_C, "kinematic", "pos_mean"), *_wk(_C, "whipple", "roll")),
    ),
    Quote(
        "docs/whipple.md", "The servo holds it with 0.58 N m.", "whipple_compare", _wk(_C, "whipple", "tmax")
    ),
    Quote(
        "docs/whipple.md",
        "(mean 0.18 against 0.14 m under C, 0.18 against 0.13 m under C-bar; max 0.55 against 0.54 / 0.50 m)",
        "whipple_compare",
        (
            *_wk(_F8, "whipple", "pos_mean"),
            *_wk(_F8, "kinematic", "pos_mean"),
            *_wk(_F8B, "whipple", "pos_mean"),
            *_wk(_F8B, "kinematic", "pos_mean"),
            *_wk(_F8, "whipple", "pos_max"),
            *_wk(_F8, "kinematic", "pos_max"),
            *_wk(_F8B, "kinematic", "pos_max"),
        ),
    ),  # fmt: skip
    Quote(
        "docs/whipple.md",
        "(20 N m for 1.3-1.4 % of the samples), lags its command by up to 16-17 deg and lets the fork pass "
        "the stop to 42 deg",
        "whipple_compare",
        (
            *_wk(_F8, "whipple", "tmax", "saturated_pct"),
            *_wk(_F8B, "whipple", "saturated_pct"),
            *_wk(_F8, "whipple", "servo"),
            *_wk(_F8B, "whipple", "servo"),
            *_wk(_F8, "whipple", "steer"),
        ),
    ),  # fmt: skip
    Quote(
        "docs/whipple.md", "The rear drive peaks at 10.7 N m.", "whipple_compare", _wk(_F8, "whipple", "rear")
    ),
    Quote(
        "docs/whipple.md",
        "(amplitude 2.00 against 2.01 deg, pivot max 68.9 against 70.6 deg). The steer servo holds the fork "
        "at zero with at most 0.70 N m",
        "whipple_compare",
        (
            *_wk(_ST, "kinematic", "orbit_amplitude_deg"),
            *_wk(_ST, "whipple", "orbit_amplitude_deg"),
            *_wk(_ST, "kinematic", "pivot_max_deg"),
            *_wk(_ST, "whipple", "pivot_max_deg", "tmax"),
        ),
    ),  # fmt: skip
    Quote(
        "docs/whipple.md",
        "the 2 deg orbit (2.00 against 2.01 deg); the position errors agree (mean 0.005 m)",
        "whipple_compare",
        (
            None,
            *_wk(_SW, "kinematic", "orbit_amplitude_deg"),
            *_wk(_SW, "whipple", "orbit_amplitude_deg"),
            *_wk(_SW, "whipple", "pos_mean"),
        ),
    ),  # fmt: skip
    Quote(
        "docs/whipple.md",
        "3.9 against 6.8 deg, steer max 14 against 24 deg); its servo saturates on 0.08 % of the samples",
        "whipple_compare",
        (
            *_wk(_SW, "whipple", "roll"),
            *_wk(_SW, "kinematic", "roll"),
            *_wk(_SW, "whipple", "steer"),
            *_wk(_SW, "kinematic", "steer"),
            *_wk(_SW, "whipple", "saturated_pct"),
        ),
    ),  # fmt: skip
    Quote(
        "docs/whipple.md",
        "error stays at 0.025-0.029 m from 1 to 5 m/s",
        "whipple_compare",
        (*_wk(_V1, "kinematic", "pos_mean"), *_wk(_V5, "kinematic", "pos_mean"), None, None),
    ),
    Quote(
        "docs/whipple.md",
        "0.047 m at 1 m/s, 0.059 at 2.1, 0.243 at 3.5 and 0.373 m at 5 m/s, while its roll still follows "
        "the laws' target to 0.03-0.26 deg",
        "whipple_compare",
        (
            *_wk(_V1, "whipple", "pos_mean"),
            None,
            *_wk(_C, "whipple", "pos_mean"),
            None,
            *_wk(_V35, "whipple", "pos_mean"),
            None,
            *_wk(_V5, "whipple", "pos_mean"),
            None,
            *_wk(_V35, "whipple", "roll"),
            *_wk(_V5, "whipple", "roll"),
        ),
    ),  # fmt: skip
    Quote(
        "docs/whipple.md",
        "the bike falls (at 2.1 and 3.9 s)",
        "whipple_compare",
        _wk(_BW(2), "whipple", "fell_at_s") + _wk(_BW(3), "whipple", "fell_at_s"),
        "digits",
        "event times of deterministic runs, rounded by the doc to 0.1 s (the table gives them to 10 ms)",
    ),
    Quote(
        "docs/whipple.md",
        "by up to 6.8 deg at 5 rad/s, 1.7 at 10, 0.42 at 20, 0.11 at 40 and 0.03 at 80, but the position "
        "error stays 0.059 m",
        "whipple_compare",
        (
            *_wk(_BW(5), "whipple", "servo"),
            None,
            *_wk(_BW(10), "whipple", "servo"),
            None,
            *_wk(_BW(20), "whipple", "servo"),
            None,
            *_wk(_C, "whipple", "servo"),
            None,
            *_wk(_BW(80), "whipple", "servo"),
            None,
            *_wk(_C, "whipple", "pos_mean"),
        ),
    ),  # fmt: skip
    Quote(
        "docs/whipple.md",
        "(12.0 N m at 5 rad/s, 95.7 at 40, as that formula gives). At 80 rad/s the demand is 244 N m",
        "whipple_compare",
        (
            *_wk(_BW(5), "whipple", "tdemand"),
            None,
            *_wk(_C, "whipple", "tdemand"),
            None,
            None,
            *_wk(_BW(80), "whipple", "tdemand"),
        ),
    ),  # fmt: skip
    Excluded(
        "docs/whipple.md",
        "bikebot roa --model whipple --speeds 0.6:2.4:0.2 --grid 11 --horizon 3 --jobs 2",
        "the Whipple RoA table, v1* and v2* on it: 1331 Drake runs (about 0.9 CPU s per point, 20 min of "
        "CPU here); its own command re-measures them (resumable)",
    ),
    Excluded(
        "docs/whipple.md",
        "took 5 min 21 s wall, 226 s CPU of the worker processes",
        _TIMING,
    ),
    # docs/gains.md
    Quote(
        "docs/gains.md",
        "| printed a0 = 25, a1 = 180 | continuous | -440, -9.40, -4.77, -0.30 +- 0.48j (x2), 0 (pivot), "
        "**+1.96** | no |",
        "gains",
        (None, None, "pc_r0", "pc_r1", "pc_r2", "pc_p0_re", "pc_p0_im", "pc_r3", "pc_r4"),
    ),
    Quote(
        "docs/gains.md",
        "| printed a0 = 25, a1 = 180 | 100 Hz | ..., **+1.96**, and a mode with abs(z) = 3.47 | no |",
        "gains",
        (None, None, None, "ps_r3", "ps_zmax"),
    ),
    *(
        Quote(
            "docs/gains.md",
            f"| defaults a0 = 180, a1 = 25 | {kind} | {cells} | yes |",
            "gains",
            (
                None,
                None,
                *((None,) if kind == "100 Hz" else ()),
                *(
                    f"d{k}_{n}"
                    for n in ("r0", "p0_re", "p0_im", "r1", "p1_re", "p1_im", "p2_re", "p2_im", "r2")
                ),
            ),
        )
        for k, kind, cells in (
            (
                "c",
                "continuous",
                "-9.40, -6.91 +- 12.29j, -6.35, -0.308 +- 0.472j, -0.302 +- 0.477j, 0 (pivot)",
            ),
            ("s", "100 Hz", "-9.90, -7.19 +- 12.97j, -6.39, -0.308 +- 0.472j, -0.302 +- 0.477j, 0 (pivot)"),
        )
    ),  # fmt: skip
    Quote(
        "docs/gains.md",
        "The along-track modes, -9.40 and -0.30 +- 0.48j, are exactly the roots",
        "gains",
        ("dc_r0", "dc_p2_re", "dc_p2_im"),
    ),
    Quote(
        "docs/gains.md",
        "the coupled loop has -6.91 +- 12.29j and -6.35 instead",
        "gains",
        ("dc_p0_re", "dc_p0_im", "dc_r1"),
    ),
    Quote("docs/gains.md", "has a real eigenvalue at +1.96 1/s", "gains", ("pc_r4", None)),
    Quote(
        "docs/gains.md",
        "the bike falls within 2 s of a 0.3 m offset start",
        "line_printed_gains",
        ("fell_at_s", None),
        "upper",
        "the doc gives a bound: the fall must come before it",
    ),
    # docs/equations.md: figures of other docs' runs, quoted again
    Quote(
        "docs/equations.md",
        "just below where tau_s changes sign (0.51 m/s)",
        "steering_torque_zero",
        ("v_zero",),
    ),
    Quote(
        "docs/equations.md",
        "the largest orbit (1.06 deg for Table 1)",
        "orbit_feasibility",
        ("A_max_deg", None),
    ),
    Quote(
        "docs/equations.md",
        "Table 1's momentum holds orbits up to 1.06 deg.",
        "orbit_feasibility",
        (None, "A_max_deg"),
    ),
    Quote(
        "docs/equations.md",
        "the rider plant under C (mean error 0.142 m",
        "rider_r6_passive",
        ("rider_position_error_mean_m",),
    ),
    # README.md: the demo, the open-loop fall, the sign change, the "8" under C
    Excluded(
        "README.md",
        "After the setup it takes 39 s of CPU time",
        _TIMING + " (the demo's CPU and wall time)",
    ),
    Quote(
        "README.md",
        "switching: stationary->moving at 18.29 s (1.21 m/s), moving->transition at 37.37 s (1.90 m/s), "
        "transition->stationary at 42.37 s (0.00 m/s); fell: False; moving-phase position error max "
        "0.149 m (paper: 0.4 m); pivot max 68.9 deg",
        "demo",
        (
            "switch0_t",
            "switch0_v",
            "switch1_t",
            "switch1_v",
            "switch2_t",
            "switch2_v",
            "moving_error_max_m",
            None,
            "pivot_max_deg",
        ),
    ),  # fmt: skip
    Quote(
        "README.md",
        '"8" under C-bar: duration reached; position error mean 0.149 m, max 0.490 m after 10 s',
        "demo",
        (None, "f8_mean_m", "f8_max_m", None),
    ),
    Quote(
        "README.md",
        "+-3.70 1/s, and it reaches the 30 deg fall angle at t = 1.109 s, against 1.108 s for the linearised",
        "demo",
        ("lam_neg", None, None, "fall_time_s", "predicted_fall_time_s"),
    ),
    Quote(
        "README.md",
        "The switching run uses omega_s = 314.2 rad/s (11.3 N m s). The 2 deg orbit fits within the pivot "
        "limits of Eq. (21) from 10.70 N m s on",
        "demo",
        ("omega_s", "H", None, None, "H_need"),
    ),
    Quote(
        "README.md",
        "(0.16 m mean, 0.53 m at most: `bikebot simulate --scenario figure8 --sensors paper`",
        "f8_paper_sensors",
        ("position_error_mean_m", "position_error_max_m"),
    ),
    Quote("README.md", "Table 1 holds a 0.8 deg orbit.", "stationary_orbit08", (None, "orbit_amplitude_deg")),
    Quote(
        "README.md",
        "which changes sign at v = 0.51 m/s for Table 1.",
        "steering_torque_zero",
        ("v_zero", None),
    ),
    # docs/distributed.md: timings only
    Excluded(
        "docs/distributed.md",
        "| one process (`--scheduler in-process`) | 54.4 s | 17.6 |",
        _TIMING + "; benchmarks/bench_sweeps.py re-measures the three modes in one run",
    ),
    Excluded(
        "docs/distributed.md",
        "| one process | 59.6 s | 16.1 | 10.2 s | 93.7 | 1.00 |",
        _TIMING + "; benchmarks/bench_sweeps.py re-measures the three modes in one run",
    ),
    Excluded(
        "docs/distributed.md",
        "whole sweep takes about 11 s of CPU in one process",
        _TIMING,
    ),
]

# -- docs/robustness.md: the campaigns, re-run one or two values at a time ------


def campaign(*args: str) -> dict:
    """``bikebot campaign ARGS --json`` into a fresh store, in this process
    (``--scheduler in-process``). Per value v (as ``f"{v:g}"``): ``ok_v``
    (runs that survived), ``runs_v``, ``lo_v`` / ``hi_v`` (the Wilson 95 %
    interval), ``mean_v`` / ``peak_v`` (the survivors' mean and peak position
    error, m; None without survivors); and ``survives_up_to`` and
    ``first_fall`` (the first value, in the order given, with a fall)."""
    with tempfile.TemporaryDirectory(prefix="docs_figures_") as tmp:
        json_path = Path(tmp) / "c.json"
        proc = _cli("campaign", *args, "--out", tmp, "--json", str(json_path), "--scheduler", "in-process")
        if proc.returncode != 0:
            raise RuntimeError(
                f"bikebot campaign {' '.join(args)} exited {proc.returncode}: {proc.stderr.strip()}"
            )
        data = json.loads(json_path.read_text())
    m = {"survives_up_to": data["survives_up_to"], "first_fall": None}
    for r in data["results"]:
        v = f"{r['value']:g}"
        m.update({f"ok_{v}": r["successes"], f"runs_{v}": r["runs"], f"lo_{v}": r["ci95"][0],
                  f"hi_{v}": r["ci95"][1], f"mean_{v}": r["position_error_mean_m"],
                  f"peak_{v}": r["position_error_max_m"]})  # fmt: skip
        if m["first_fall"] is None and r["successes"] < r["runs"]:
            m["first_fall"] = r["value"]
    return m


#: The R = 6 m "8" of docs/robustness.md's campaigns.
E8 = ("--scenario", "figure8", "--radius", "6", "--speed", "2.1", "--duration", "30", "--sensors", "paper")


def _camp(fault, values, *extra, runs=8):
    args = ("--fault", fault, "--values", values, "--runs", str(runs), *extra)
    return Measurement("bikebot campaign " + " ".join(args), functools.partial(campaign, *args))


MEASUREMENTS.update(
    {
        "camp_base_C": _camp("delay", "0", *E8),
        "camp_base_Cbar": _camp("delay", "0", *E8, "--controller", "Cbar"),
        "camp_gust_C": _camp("gust", "20,22.5", *E8),
        "camp_gust_Cbar": _camp("gust", "20,22.5", *E8, "--controller", "Cbar"),
        "camp_spin_Cbar": _camp("spindown", "0.3", *E8, "--controller", "Cbar"),
        "camp_delay": _camp("delay", "0.0275,0.03", *E8),
        "camp_srl": _camp("steer_rate_limit", "0.8", *E8),
        "camp_bias": _camp("roll_bias", "3", *E8),
        "camp_gps": _camp("gps_dropout", "3", *E8),
        "camp_noise": _camp("noise", "3", *E8),
        "camp_Jb": _camp("mismatch:J_b", "0.8", *E8),
        "camp_hb": _camp("mismatch:h_b", "1.2", *E8),
        "camp_pivot": _camp("pivot_stuck", "2", *E8, "--controller", "Cbar"),
        "camp_l_C": _camp("mismatch:l", "0.8", *E8),
        # ideal sensors: every seed is the same run (the doc), so one run per value
        "camp_spin_stat": _camp(
            "spindown",
            "10000,3000",
            "--scenario",
            "stationary",
            "--duration",
            "30",
            "--sensors",
            "ideal",
            "--controller",
            "Cbar",
            "--set",
            "omega_s=314.16",
            runs=1,
        ),  # fmt: skip
    }
)


def _campaign_row(values, measured, survivors, *, up_to=False, each=False):
    """The keys of a row of docs/robustness.md's campaign tables, in the
    order of its numbers: the values (settings, not figures), "k/n" per value
    (once for "8/8 each"), the Wilson interval per value (not in the "each"
    tables), the survivors' means, then their peaks, then "survives up to"
    (``up_to``: the measured values decide it). A value not in ``measured``
    is not re-measured (None)."""
    key = lambda name, v: f"{name}_{v:g}" if v in measured else None  # noqa: E731
    keys = [None] * len(values)
    if each:
        first = next((v for v in values if v in measured), None)
        keys += [key("ok", first) if first is not None else None, key("runs", first) if first else None]
    else:
        for v in values:
            keys += [key("ok", v), key("runs", v)]
        for v in values:
            keys += [key("lo", v), key("hi", v)]
    keys += [key("mean", v) for v in survivors] + [key("peak", v) for v in survivors]
    if not each:
        keys.append("survives_up_to" if up_to else None)
    return tuple(keys)


_CAMP = (
    "seeded runs (seeds 0-7), deterministic: the doc rounds to the digits shown; only the values the "
    "command re-runs are checked, the others of the row are not re-measured here (its whole command, "
    "above in the doc, takes tens of minutes)"
)
_UP_TO = "; 'survives up to' is checked where the re-run values straddle the boundary"
_CAMP_EXCLUDED = (
    "not re-measured by this tool: {n} runs of 30 s ({why}); the row's command in the doc re-measures it "
    "into a store (a rerun reads the runs back)"
)
_MM_VALUES = {"": (0.8, 0.9, 1.1, 1.2), "wide": (0.5, 0.6, 0.7, 1.3, 1.4, 1.5)}

REGISTRY += [
    Quote(
        "docs/robustness.md",
        "| `gust` (N m s), C | 5, 10, 20, 22.5, 25, 27.5, 30, 40 | 8/8, 8/8, 8/8, 0/8, 0/8, 0/8, 0/8, 0/8 | "
        "0.68-1.00, 0.68-1.00, 0.68-1.00, 0.00-0.32, 0.00-0.32, 0.00-0.32, 0.00-0.32, 0.00-0.32 | "
        "0.197, 0.316, 0.753, -, -, -, -, - / 0.58, 0.64, 1.21, -, -, -, -, - | 20.0 |",
        "camp_gust_C",
        _campaign_row((5, 10, 20, 22.5, 25, 27.5, 30, 40), (20, 22.5), (5, 10, 20), up_to=True),
        why=_CAMP + _UP_TO,
    ),
    Quote(
        "docs/robustness.md",
        "| `gust` (N m s), C-bar | 5, 10, 20, 30, 40 | 8/8, 8/8, 8/8, 0/8, 0/8 | 0.68-1.00, 0.68-1.00, "
        "0.68-1.00, 0.00-0.32, 0.00-0.32 | 0.176, 0.279, 0.627, -, - / 0.52, 0.58, 0.95, -, - | 20.0 |",
        "camp_gust_Cbar",
        _campaign_row((5, 10, 20, 30, 40), (20,), (5, 10, 20)),
        why=_CAMP,
    ),
    Quote(
        "docs/robustness.md",
        "| `gust` (N m s), C-bar, near the boundary | 20, 22.5, 25, 27.5, 30 | 8/8, 1/8, 0/8, 0/8, 0/8 | "
        "0.68-1.00, 0.02-0.47, 0.00-0.32, 0.00-0.32, 0.00-0.32 | 0.627, 0.803, -, -, - / 0.95, 1.26, -, -, - "
        "| 20.0 |",
        "camp_gust_Cbar",
        _campaign_row((20, 22.5, 25, 27.5, 30), (20, 22.5), (20, 22.5), up_to=True),
        why=_CAMP + _UP_TO,
    ),
    Quote(
        "docs/robustness.md",
        "| `spindown` (tau, s), C-bar | 30, 10, 3, 1, 0.3 | 8/8, 8/8, 8/8, 8/8, 8/8 | 0.68-1.00, 0.68-1.00, "
        "0.68-1.00, 0.68-1.00, 0.68-1.00 | 0.143, 0.151, 0.157, 0.158, 0.158 / 0.52, 0.55, 0.57, 0.57, 0.57 "
        "| 0.3 |",
        "camp_spin_Cbar",
        _campaign_row((30, 10, 3, 1, 0.3), (0.3,), (30, 10, 3, 1, 0.3)),
        why=_CAMP,
    ),
    Quote(
        "docs/robustness.md",
        "| `delay` (s) | 0, 0.01, 0.0125, 0.015, 0.0175, 0.02, 0.0225, 0.025, 0.0275, 0.03, 0.035, 0.04, "
        "0.05 "
        "| 8/8, 8/8, 8/8, 8/8, 8/8, 8/8, 8/8, 8/8, 8/8, 7/8, 0/8, 0/8, 0/8 | 0.68-1.00 at each of 0-0.0275, "
        "0.53-0.98, 0.00-0.32, 0.00-0.32, 0.00-0.32 | 0.147, 0.150, 0.150, 0.148, 0.145, 0.142, 0.140, "
        "0.146, 0.348, 0.545, -, -, - / 0.54, 0.56, 0.56, 0.55, 0.53, 0.52, 0.50, 0.51, 0.61, 1.53, -, -, - "
        "| 0.0275 |",
        "camp_delay",
        (
            *[None] * 13,  # the values
            *[None] * 16,
            "ok_0.0275",
            "runs_0.0275",
            "ok_0.03",
            "runs_0.03",
            *[None] * 6,
            # "0.68-1.00 at each of 0-0.0275", then 0.03's interval, then 35-50 ms (not re-run)
            "lo_0.0275",
            "hi_0.0275",
            None,
            None,
            "lo_0.03",
            "hi_0.03",
            *[None] * 6,
            *[None] * 8,
            "mean_0.0275",
            "mean_0.03",
            *[None] * 8,
            "peak_0.0275",
            "peak_0.03",
            "survives_up_to",
        ),  # fmt: skip
        why=_CAMP + _UP_TO,
    ),
    Quote(
        "docs/robustness.md",
        "| `steer_rate_limit` | 0.95, 0.9, 0.8 | 8/8, 8/8, 8/8 | 0.68-1.00, 0.68-1.00, 0.68-1.00 | "
        "0.146, 0.145, 0.138 / 0.53, 0.53, 0.49 | 0.8 |",
        "camp_srl",
        _campaign_row((0.95, 0.9, 0.8), (0.8,), (0.95, 0.9, 0.8)),
        why=_CAMP,
    ),
    Quote(
        "docs/robustness.md",
        "| `roll_bias` (deg) | 1, 2, 3 | 8/8, 8/8, 8/8 | 0.68-1.00, 0.68-1.00, 0.68-1.00 | "
        "0.606, 1.312, 2.024 / 0.73, 1.48, 2.24 | 3.0 |",
        "camp_bias",
        _campaign_row((1, 2, 3), (3,), (1, 2, 3)),
        why=_CAMP,
    ),
    Quote(
        "docs/robustness.md",
        "| `gps_dropout` (s) | 1, 3 | 8/8, 8/8 | 0.68-1.00, 0.68-1.00 | 0.161, 0.465 / 0.54, 2.95 | 3.0 |",
        "camp_gps",
        _campaign_row((1, 3), (3,), (1, 3)),
        why=_CAMP,
    ),
    Quote(
        "docs/robustness.md",
        "| `noise` | 3 | 8/8 | 0.68-1.00 | 0.149 / 0.54 | 3.0 |",
        "camp_noise",
        _campaign_row((3,), (3,), (3,), up_to=True),
        why=_CAMP + "; the row's one value is re-run whole",
    ),
    Quote(
        "docs/robustness.md",
        "| `mismatch:J_b` | 0.8, 1.2 | 8/8, 8/8 | 0.68-1.00, 0.68-1.00 | 0.146, 0.147 / 0.54, 0.54 | 1.2 |",
        "camp_Jb",
        _campaign_row((0.8, 1.2), (0.8,), (0.8, 1.2)),
        why=_CAMP,
    ),
    Quote(
        "docs/robustness.md",
        "| `mismatch:h_b` | 0.8, 1.2 | 8/8, 8/8 | 0.68-1.00, 0.68-1.00 | 0.153, 0.151 / 0.52, 0.55 | 1.2 |",
        "camp_hb",
        _campaign_row((0.8, 1.2), (1.2,), (0.8, 1.2)),
        why=_CAMP,
    ),
    Quote(
        "docs/robustness.md",
        "| `pivot_stuck` (s), C-bar | 2 | 8/8 | 0.68-1.00 | 0.148 / 0.54 | 2.0 |",
        "camp_pivot",
        _campaign_row((2,), (2,), (2,), up_to=True),
        why=_CAMP + "; the row's one value is re-run whole",
    ),
    Quote(
        "docs/robustness.md",
        "| none (`delay` = 0), C | - | 8/8 | 0.147 / 0.54 |",
        "camp_base_C",
        (None, None, "ok_0", "runs_0", "mean_0", "peak_0"),
        why=_CAMP,
    ),
    Quote(
        "docs/robustness.md",
        "| none (`delay` = 0), C-bar | - | 8/8 | 0.136 / 0.49 |",
        "camp_base_Cbar",
        (None, None, "ok_0", "runs_0", "mean_0", "peak_0"),
        why=_CAMP,
    ),
    Quote("docs/robustness.md", "Fault-free: C 0.147 m,", "camp_base_C", ("mean_0",), why=_CAMP),
    Quote(
        "docs/robustness.md",
        "C-bar 0.136 m mean position error (8/8 each)",
        "camp_base_Cbar",
        ("mean_0", "ok_0", "runs_0"),
        why=_CAMP,
    ),
    Quote(
        "docs/robustness.md",
        "| `mismatch:l`, C | 0.8, 0.9, 1.1, 1.2 | 8/8 each | 0.191, 0.164, 0.136, 0.131 / 0.55, 0.54, 0.54, "
        "0.54 |",
        "camp_l_C",
        _campaign_row((0.8, 0.9, 1.1, 1.2), (0.8,), (0.8, 0.9, 1.1, 1.2), each=True),
        why=_CAMP + "; '8/8 each' is checked on the value re-run",
    ),
    Quote(
        "docs/robustness.md",
        "it survives tau = 10000 s and falls at tau = 3000 s",
        "camp_spin_stat",
        ("survives_up_to", "first_fall"),
        why="the campaign's survives_up_to and its first value with a fall, one deterministic run per value "
        "(ideal sensors: every seed is the same run)",
    ),
    Excluded(
        "docs/robustness.md",
        "time, 28.66, 15.96, 11.00 and 9.79 s), so these intervals overstate what",
        "the stationary falls' times: a campaign's JSON keeps no fall time; `bikebot simulate --scenario "
        "stationary --sensors ideal --controller Cbar --set omega_s=314.16` with the spin-down gives them "
        "(the snippet in the doc), not registered this round",
    ),
    *(
        Excluded(
            "docs/robustness.md",
            f"| `mismatch:{p}`, {label} | {', '.join(f'{v:g}' for v in _MM_VALUES[rng])} | 8/8 each |",
            _CAMP_EXCLUDED.format(
                n=8 * len(_MM_VALUES[rng]),
                why="8 runs per value; the rows of this table agree to 0.7 cm within +-20 % (the doc), "
                "and `mismatch:l`, C is re-measured at 0.8 as their representative",
            ),
        )
        for rng in _MM_VALUES
        for label in ("C", "C-bar")
        for p in ("m_b", "l", "l_t", "I_z", "omega_s")
        if (p, label, rng) != ("l", "C", "")
    ),
    *(
        Excluded(
            "docs/robustness.md",
            row,
            'the first round\'s table on the R = 4 m "8" (20 s, 4 runs per value): its delay rows were run '
            "before the delay's correction (the values run are not today's), and its other rows were "
            "superseded by the 8-run R = 6 m campaigns, re-measured above; its commands are in the doc",
        )
        for row in (
            "| none | - | 4 | 0.200 / 0.63 |",
            "| `delay` (corrected; run as 10-50 ms) |",
            "| `delay`, ideal sensors (run as 10-30 ms) |",
            "| `delay`, on the line (run as 0-30 ms) |",
            "| `steer_rate_limit` | 0.95, 0.9, 0.8, 0.7, 0.5, 0.3 |",
            "| `mismatch:J_b` | 0.8, 0.9, 1.1, 1.2 | 4 each |",
            "| `mismatch:h_b` | 0.8, 1.2 | 4 each |",
            "| `roll_bias` | 0.5, 1, 2, 3 deg |",
            "| `gps_dropout` | 0.5, 1, 2, 3 s |",
            "| `noise` | x2, x3 |",
            "| `pivot_stuck` (C-bar; without it 0.178 / 0.58) |",
        )
    ),
]

# -- docs/linearization.md: C-bar ---------------------------------------------


def cbar_linearization() -> dict:
    """C-bar on the line: with eps_d = 0 the roll pair at 100 Hz (the mode of
    largest |imag|; the same at 0.6, 2.1 and 4 m/s, so taken at 2.1) and the
    linear range at 2.1 m/s, continuous and at 100 Hz; with Table 1's
    eps_d = 2 rad/s^2 the smallest and largest linear range over 0.7-4 m/s
    (deg of initial roll, ``linear_range``'s ``roll_max_rad`` of the limit
    that binds first)."""
    from bikebot_drake.analysis import eigs
    from bikebot_drake.params import BikebotParams

    def record(p, v, period):
        return eigs.linearization_record(p, speed=v, controller="Cbar", period=period)

    def binds_deg(rec):
        rng = rec["linear_range"]
        return math.degrees(rng["roll_max_rad"][rng["binding"]])

    p0 = BikebotParams().replace(eps_d=0.0)
    sampled = record(p0, 2.1, 0.01)
    pair = max((complex(re, im) for re, im in sampled["eigenvalues"]), key=lambda z: abs(z.imag))
    ranges = [binds_deg(record(BikebotParams(), v, None)) for v in (0.7, 1.2, 2.1, 4.0)]
    return {
        "pair_re_s": pair.real,
        "pair_im_s": abs(pair.imag),
        "range0_c_deg": binds_deg(record(p0, 2.1, None)),
        "range0_s_deg": binds_deg(sampled),
        "range_min_deg": min(ranges),
        "range_max_deg": max(ranges),
    }


MEASUREMENTS["cbar_linearization"] = Measurement(
    "bikebot linearize --controller Cbar --speed V [--eps-d 0] [--period 0.01] (linearization_record)",
    cbar_linearization,
)

REGISTRY += [
    Quote(
        "docs/linearization.md",
        "At 100 Hz the roll pair moves to -13.7 +- 4.2j.",
        "cbar_linearization",
        (None, "pair_re_s", "pair_im_s"),
        why=_LIN_ROW,
    ),
    Quote(
        "docs/linearization.md",
        "| C-bar (eps_d = 2), 0.7 to 4 m/s | |d_0| reaches eps_d: the gyro switches on and C-bar stops being "
        "C | 0.19 to 0.22 deg |",
        "cbar_linearization",
        (None, None, None, "range_min_deg", "range_max_deg"),
        why="the linear range at 0.7, 1.2, 2.1 and 4 m/s (deterministic); the doc rounds to the digits shown",
    ),
    Quote(
        "docs/linearization.md",
        "| C-bar, eps_d = 0, 2.1 m/s | pivot acceleration 6 rad/s^2 | 0.018 deg (0.004 deg at 100 Hz) |",
        "cbar_linearization",
        (None, None, None, "range0_c_deg", "range0_s_deg", None),
        why="the linear range of a linearization (deterministic); the doc rounds to the digits shown",
    ),
]

# -- docs/testing.md ------------------------------------------------------------


def registry_counts() -> dict:
    """The registry's own size, as docs/testing.md counts it: quotes, quoted
    numbers with a key (not None) and exclusions."""
    quotes = [e for e in REGISTRY if isinstance(e, Quote)]
    return {
        "quotes": len(quotes),
        "numbers": sum(k is not None for q in quotes for k in q.keys),
        "exclusions": sum(isinstance(e, Excluded) for e in REGISTRY),
    }


MEASUREMENTS["registry_counts"] = Measurement("tools/docs_figures.py's REGISTRY", registry_counts)

_SUITE_RUN = (
    "a figure of a run of the whole suite ({what}); `make coverage` / `make test` re-measure it "
    "(1-1.5 h under coverage here, minutes without), not this tool"
)
REGISTRY += [
    Quote(
        "docs/testing.md",
        "Registered (168 quotes, 657 numbers, 50 exclusions; counted with the registry's keys",
        "registry_counts",
        ("quotes", "numbers", "exclusions"),
        why="counted from the registry itself: exact",
    ),
    Excluded("docs/testing.md", "**Coverage:", _SUITE_RUN.format(what="coverage.py's total and its table")),
    Excluded(
        "docs/testing.md",
        "wall 1331 s, CPU 563 s user + 29 s sys",
        _TIMING + "; a run of the whole suite on 2 workers",
    ),
    Excluded(
        "docs/testing.md",
        "docs/whipple.md 53 s, README.md 66 s",
        _TIMING + "; the CPU of this tool's own runs",
    ),
    Excluded(
        "docs/testing.md",
        "**Mutation scores**",
        "mutmut's scores: each a mutmut run of 1-9 min per module here (`make mutation MODULE=...`), "
        "hundreds of mutants against the module's fast tests, not cheap to re-run from this tool",
    ),
]

# -- checking -----------------------------------------------------------------


def _numbers(anchor: str) -> list[str]:
    return NUMBER.findall(anchor)


def anchor_problems(entries=None, read=lambda doc: (ROOT / doc).read_text()) -> list[str]:
    """Each entry's anchor must occur exactly once in its doc, and a quote's
    anchor must hold one number per key. Returns the problems (empty: all well)."""
    problems, texts = [], {}
    for e in REGISTRY if entries is None else entries:
        if e.doc not in texts:
            try:
                texts[e.doc] = _norm(read(e.doc))
            except OSError as err:
                problems.append(f"{e.doc}: cannot read ({err.strerror})")
                texts[e.doc] = None
        text = texts[e.doc]
        if text is None:
            continue
        n = text.count(_norm(e.anchor))
        if n != 1:
            what = "not found" if n == 0 else f"found {n} times"
            problems.append(f"{e.doc}: anchor {e.anchor!r} {what}")
        if isinstance(e, Quote):
            if e.measure not in MEASUREMENTS:
                problems.append(f"{e.doc}: anchor {e.anchor!r}: no measurement {e.measure!r}")
            nums = _numbers(e.anchor)
            if len(nums) != len(e.keys):
                problems.append(f"{e.doc}: anchor {e.anchor!r} holds {len(nums)} numbers, {len(e.keys)} keys")
    return problems


def tolerance(quoted: str, tol) -> float:
    """Absolute tolerance for a quoted number text (a tuple: the largest of its parts)."""
    if isinstance(tol, tuple):
        return max(tolerance(quoted, t) for t in tol)
    if tol == "digits":
        decimals = len(quoted.split(".")[1]) if "." in quoted else 0
        return 0.5 * 10.0**-decimals * (1 + 1e-9)
    if isinstance(tol, str) and tol.endswith("%"):
        return abs(float(quoted)) * float(tol[:-1]) / 100
    return float(tol)


def check(doc: str | None = None, *, log=print) -> int:
    """Re-measure the figures (of one doc); print a line per figure; 0 all within tolerance."""
    entries = [e for e in REGISTRY if doc is None or e.doc == doc]
    problems = anchor_problems(entries)
    for p in problems:
        log(f"ANCHOR {p}")
    cache: dict[str, dict] = {}
    stale = 0
    for e in entries:
        if isinstance(e, Excluded):
            log(f"skip   {e.doc}: {e.anchor[:60]!r}: {e.why}")
            continue
        if e.measure not in cache:
            m = MEASUREMENTS[e.measure]
            try:
                cache[e.measure] = m.run()
            except Exception as err:  # a failed measurement is a finding, reported per figure
                cache[e.measure] = {"__error__": f"{type(err).__name__}: {err}"}
        got = cache[e.measure]
        if len(_numbers(e.anchor)) != len(e.keys):
            continue  # reported above as an anchor problem
        for text, key in zip(_numbers(e.anchor), e.keys, strict=True):
            if key is None:
                continue
            value = got.get(key)
            label = f"{e.doc}: {key} quoted {text}"
            where = f"[{MEASUREMENTS[e.measure].command}]"
            if "__error__" not in got and text == "-":
                ok = value is None
                log(f"{'ok    ' if ok else 'STALE '} {label}, measured {value}")
                stale += not ok
                continue
            if "__error__" in got or value is None:
                log(f"STALE  {label}, measured nothing ({got.get('__error__', 'no such figure')}) {where}")
                stale += 1
                continue
            if e.tol == "upper":  # the doc gives a bound ("within 2 s"), not a value
                ok = value <= float(text)
                log(f"{'ok    ' if ok else 'STALE '} {label} (a bound), measured {value:.6g}"
                    + ("" if ok else f" ({e.why}) {where}"))  # fmt: skip
                stale += not ok
                continue
            tol = tolerance(text, e.tol)
            if abs(value - float(text)) <= tol:
                prec = max(6, sum(c.isdigit() for c in text) + 1)  # as many digits as the doc shows, and one
                log(f"ok     {label}, measured {value:.{prec}g} (tol {tol:.3g})")
            else:
                prec = max(6, sum(c.isdigit() for c in text) + 1)
                log(f"STALE  {label}, measured {value:.{prec}g} (tol {tol:.3g}: {e.why}) {where}")
                stale += 1
    log(f"{stale} stale figure(s), {len(problems)} anchor problem(s)")
    return 1 if stale or problems else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="re-measure the figures the docs quote")
    parser.add_argument("--doc", help="one doc, e.g. docs/gyro.md (default: every doc of the registry)")
    parser.add_argument("--anchors-only", action="store_true", help="check the anchors only (fast)")
    parser.add_argument("--list", action="store_true", help="print the registry and exit")
    args = parser.parse_args(argv)
    docs = sorted({e.doc for e in REGISTRY})
    if args.doc is not None and args.doc not in docs:
        parser.exit(
            2, f"error: --doc: {args.doc!r} has no registered figures (registered: {', '.join(docs)})\n"
        )
    if args.list:
        for e in REGISTRY:
            if args.doc in (None, e.doc):
                how = e.why if isinstance(e, Excluded) else MEASUREMENTS[e.measure].command
                print(f"{e.doc}\t{type(e).__name__}\t{e.anchor}\t{how}")
        return 0
    if args.anchors_only:
        problems = anchor_problems([e for e in REGISTRY if args.doc in (None, e.doc)])
        print("\n".join(problems) or "all anchors found")
        return 1 if problems else 0
    return check(args.doc)


if __name__ == "__main__":
    sys.exit(main())
