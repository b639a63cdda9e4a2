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
    in the quoted unit), "N%" (relative) or a tuple of those (the largest).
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
            tol = tolerance(text, e.tol)
            if abs(value - float(text)) <= tol:
                log(f"ok     {label}, measured {value:.6g} (tol {tol:.3g})")
            else:
                log(f"STALE  {label}, measured {value:.6g} (tol {tol:.3g}: {e.why}) {where}")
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
