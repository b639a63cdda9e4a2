"""Fast tests of analysis/eigs.py's sweep, its records and its files, part of
the module's mutation-testing selection (docs/testing.md, scores). Before
these, ``eig_column``'s results, ``sweep_record``, ``write_sweep`` and
``_check_column`` were reached only by the 75 s ``bikebot eigs`` command
test. The eigenvalues are checked against ``numpy.linalg.eigvals`` of the
linearization's own matrices (an independent eigen-solve), the files against
rows built by hand from a sweep whose eigenvalues are chosen here."""

import csv
import json
import math

import numpy as np
import pytest

from bikebot_drake import config
from bikebot_drake.analysis import eigs
from bikebot_drake.analysis.eigs import (
    SWEEP_LOOPS,
    EigSweep,
    _boundary,
    _check_column,
    eig_column,
    eig_sweep,
    linear_range,
    linearization_record,
    parse_speed_range,
    sweep_record,
    write_sweep,
)
from bikebot_drake.analysis.linearization import ERROR_STATE_NAMES, linearize_line
from bikebot_drake.controllers import EicGains
from bikebot_drake.controllers.gyro_laws import OrbitGains, pivot_rate_upper_bound
from bikebot_drake.params import BikebotParams

P = BikebotParams()
# not the defaults, so that a column rebuilt with the default bike or gains differs
P2 = P.replace(m_b=60.0, h_b=0.7)
G2 = EicGains(a0=150.0, a1=22.0)


def _payload(controller, period, speeds, *, v_min=0.5, eps_d=None, p=P2, g=G2):
    return {
        "params": config.to_data(p),
        "gains": config.to_data(g),
        "loop": ["x", controller, eps_d],
        "period": period,
        "v_min": v_min,
        "speeds": list(speeds),
    }


def _sorted(values):
    return sorted(values, key=lambda e: (e.real, e.imag))


# ------------------------------------------------------------------ eig_column


@pytest.mark.parametrize("period", [None, 0.01])
def test_a_column_holds_the_eigenvalues_of_each_speeds_own_matrix(period):
    speeds = [0.3, 0.6, 1.0]
    col = eig_column(_payload("C", period, speeds))
    assert col["eigenvalues"][0] is None and col["stable"][0] is None and col["growth"][0] is None  # < v_min
    for i, v in enumerate(speeds[1:], start=1):
        lin = linearize_line(P2, G2, speed=v, controller="C", period=period, v_min=0.5)
        got = np.array([complex(re, im) for re, im in col["eigenvalues"][i]])
        assert len(got) == 9
        if period is None:
            want = np.linalg.eigvals(lin.A)
            np.testing.assert_allclose(got, _sorted(want), atol=1e-9)
        else:  # log(z) / T: z = exp(s T) are the eigenvalues of the sampled loop's matrix
            np.testing.assert_allclose(
                np.sort_complex(np.exp(got * period)), np.sort_complex(np.linalg.eigvals(lin.A_d)), atol=1e-9
            )
        # sorted by real part, then imaginary part
        assert [(e.real, e.imag) for e in got] == sorted((e.real, e.imag) for e in got)
        assert col["stable"][i] is bool(lin.stable)
        assert col["growth"][i] == pytest.approx(lin.max_growth, abs=1e-12)
        assert col["growth"][i] == pytest.approx(max(e.real for e in got if abs(e) > 1e-9), abs=1e-6)
    # C at 0.6 m/s is below its stability boundary, at 1 m/s above it
    assert col["stable"][1:] == [False, True]
    b = col["boundary"]
    assert 0.6 < b <= 1.0
    assert linearize_line(P2, G2, speed=b, controller="C", period=period).stable
    assert not linearize_line(P2, G2, speed=b - 1.5e-3, controller="C", period=period).stable
    json.dumps(col)  # plain data


def test_a_column_uses_the_payloads_bike_gains_and_v_min():
    col = eig_column(_payload("C", None, [1.0]))
    default = eig_column(_payload("C", None, [1.0], p=P, g=EicGains()))
    assert col["eigenvalues"] != default["eigenvalues"]
    lin = linearize_line(P2, G2, speed=1.0, controller="C")
    np.testing.assert_allclose(
        [complex(*e) for e in col["eigenvalues"][0]], _sorted(lin.eigenvalues), atol=1e-12
    )
    # a lower v_min lets C run at 0.3 m/s; the open loop runs at every speed
    assert eig_column(_payload("C", None, [0.3], v_min=0.2))["eigenvalues"][0] is not None
    assert eig_column(_payload("open", None, [0.0], v_min=0.5))["stable"] == [False]
    assert (
        eig_column(_payload("C", None, [0.5], v_min=0.5))["eigenvalues"][0] is not None
    )  # v_min itself runs


def test_a_columns_eps_d_override_reaches_the_loop():
    # C-bar with the paper's dead band is C at the equilibrium; with eps_d = 0 its K differs
    band = eig_column(_payload("Cbar", None, [2.0], eps_d=None, p=P))
    c = eig_column(_payload("C", None, [2.0], p=P))
    kink = eig_column(_payload("Cbar", None, [2.0], eps_d=0.0, p=P))
    np.testing.assert_allclose(band["eigenvalues"], c["eigenvalues"], atol=1e-9)
    lin0 = linearize_line(P.replace(eps_d=0.0), G2, speed=2.0, controller="Cbar")
    np.testing.assert_allclose(
        [complex(*e) for e in kink["eigenvalues"][0]], _sorted(lin0.eigenvalues), atol=1e-9
    )
    assert not np.allclose(kink["eigenvalues"], c["eigenvalues"], atol=1e-6)
    # the gyro keeps C-bar without a dead band stable where C is not: no boundary
    col = eig_column(_payload("Cbar", None, [0.55, 1.5], eps_d=0.0, p=P2))
    assert col["stable"] == [True, True] and col["boundary"] is None


# ------------------------------------------------------------------- boundary


@pytest.mark.parametrize(
    "stable",
    [
        [None, None, None],  # the loop never runs
        [None, True, True],  # stable wherever it runs
        [False, False, False],  # stable nowhere
        [False, True, False],  # unstable at the end of the sweep: no speed above which it is stable
    ],
)
def test_no_boundary_when_stability_never_settles(stable, monkeypatch):
    monkeypatch.setattr(eigs, "_lin", lambda *a: pytest.fail("no bisection expected"))
    assert _boundary(P, G2, "C", None, None, 0.5, np.array([0.4, 0.6, 1.0]), stable) is None


def test_the_boundary_bisects_above_the_last_unstable_speed_to_a_millimetre_per_second():
    true = _boundary(P2, G2, "C", None, None, 0.5, np.array([0.55, 1.5]), [False, True])
    assert 0.55 < true <= 1.5
    assert linearize_line(P2, G2, speed=true, controller="C").stable
    assert not linearize_line(P2, G2, speed=true - 1e-3 - 1e-9, controller="C").stable
    # made-up flags: the bisection starts after the *last* unstable speed of the sweep
    speeds = np.array([0.55, true + 0.05, true + 0.1, 1.5])
    b = _boundary(P2, G2, "C", None, None, 0.5, speeds, [False, True, False, True])
    assert true + 0.1 < b <= true + 0.1 + 1e-3
    # the sampled loop's boundary is its own (the hold moves it)
    sampled = _boundary(P2, G2, "C", None, 0.05, 0.5, np.array([0.55, 1.5]), [False, True])
    assert linearize_line(P2, G2, speed=sampled, controller="C", period=0.05).stable
    assert not linearize_line(P2, G2, speed=sampled - 1e-3 - 1e-9, controller="C", period=0.05).stable


# ------------------------------------------------------------- _check_column


def test_a_well_formed_column_passes_the_check():
    _check_column(
        {"eigenvalues": [None, [[1.0, 0.0]]], "stable": [None, True], "growth": [None, 1.0], "boundary": 0.7}
    )
    _check_column({"eigenvalues": [], "stable": [], "growth": [], "boundary": None})
    with pytest.raises(KeyError):  # a column without its boundary: the store recomputes it
        _check_column({"eigenvalues": [], "stable": [], "growth": []})


@pytest.mark.parametrize(
    "result,match",
    [
        (
            {"eigenvalues": [[]], "stable": [True, True], "growth": [1.0, 1.0], "boundary": None},
            r"^eigenvalues, stable and growth differ in length \(one entry per speed each\): "
            r"eigenvalues has 1, stable has 2, growth has 2$",
        ),
        ({"eigenvalues": [[], []], "stable": [True], "growth": [1.0, 1.0], "boundary": None}, "stable has 1"),
        (
            {"eigenvalues": [[], []], "stable": [True, True], "growth": [1.0], "boundary": None},
            "growth has 1",
        ),
        (
            {"eigenvalues": [[]], "stable": [True], "growth": [1.0], "boundary": "fast"},
            "boundary .* got 'fast'",
        ),
        (
            {"eigenvalues": [[]], "stable": [True], "growth": [1.0], "boundary": math.nan},
            "boundary .* got nan",
        ),
    ],
)
def test_a_misshapen_column_is_refused_naming_the_list_and_its_length(result, match):
    with pytest.raises(ValueError, match=match) as e:
        _check_column(result)
    assert "\n" not in str(e.value)


# --------------------------------------------------------------------- sweep


def test_a_sweep_gathers_its_columns_and_a_store_gives_them_back(tmp_path, monkeypatch):
    loops = (("C", "C", None), ("gyro", "gyro", None))
    calls = []
    real = eigs.eig_column
    monkeypatch.setattr(eigs, "eig_column", lambda payload: calls.append(payload["loop"][0]) or real(payload))
    ticks = []

    def sweep():  # the same sweep, twice: the second from the store
        return eig_sweep([0.3, 0.6, 1.0], P2, G2, period=0.02, loops=loops, store_dir=tmp_path,
                         progress=lambda: ticks.append(1))  # fmt: skip

    sw = sweep()
    assert sorted(calls) == ["C", "C", "gyro", "gyro"] and len(ticks) == 2 * 2 * 3
    assert sw.period == 0.02 and sw.v_min == eigs.V_MIN and sw.speeds.tolist() == [0.3, 0.6, 1.0]
    for name, controller, _ in loops:
        for kind, T in (("continuous", None), ("sampled", 0.02)):
            col = real(_payload(controller, T, [0.3, 0.6, 1.0], v_min=eigs.V_MIN))
            assert sw.stable[name][kind] == col["stable"] and sw.growth[name][kind] == col["growth"]
            assert sw.boundaries[name][kind] == col["boundary"]
            for got, want in zip(sw.eigenvalues[name][kind], col["eigenvalues"], strict=True):
                if want is None:
                    assert got is None
                else:
                    assert isinstance(got, np.ndarray) and got.dtype == complex
                    np.testing.assert_array_equal(got, [complex(*e) for e in want])
    assert (
        sw.eigenvalues["C"]["continuous"][0] is None and sw.eigenvalues["gyro"]["continuous"][0] is not None
    )
    assert len(list(tmp_path.glob("eigs_*.json"))) == 4
    # a rerun reads every column back, and still fills its progress bar
    calls.clear(), ticks.clear()
    again = sweep()
    assert calls == [] and len(ticks) == 12
    assert again.stable == sw.stable and again.boundaries == sw.boundaries
    np.testing.assert_array_equal(
        again.eigenvalues["gyro"]["sampled"][1], sw.eigenvalues["gyro"]["sampled"][1]
    )
    # another period is another sampled column (the continuous one is the same and read
    # back); fresh recomputes; a misshapen file is recomputed
    eig_sweep([0.3, 0.6, 1.0], P2, G2, period=0.01, loops=loops[:1], store_dir=tmp_path)
    assert calls == ["C"] and len(list(tmp_path.glob("eigs_C_sampled-*.json"))) == 2  # one file each
    calls.clear()
    eig_sweep([0.3, 0.6, 1.0], P2, G2, period=0.02, loops=loops[:1], store_dir=tmp_path, fresh=True)
    assert calls == ["C", "C"]
    calls.clear()
    path = next(tmp_path.glob("eigs_C_continuous-*.json"))
    rec = json.loads(path.read_text())
    rec["result"]["growth"] = rec["result"]["growth"][:1]
    path.write_text(json.dumps(rec))
    eig_sweep([0.3, 0.6, 1.0], P2, G2, period=0.02, loops=loops[:1], store_dir=tmp_path)
    assert calls == ["C"]


@pytest.mark.parametrize("period", [0.0, -0.01, math.nan, math.inf])
def test_a_sweep_refuses_a_bad_period_naming_it(period):
    with pytest.raises(ValueError, match=r"period must be > 0 s, got"):
        eig_sweep([1.0], P, period=period, loops=(("open", "open", None),))


# ------------------------------------------------------------ record and files


def _hand_sweep():
    """Two loops, two speeds, eigenvalues chosen here (unsorted), C not run at 0.3."""
    sw = EigSweep(np.array([0.3, 1.25]), 0.02, 0.5)
    sw.eigenvalues = {
        "gyro": {
            "continuous": [np.array([1 + 2j, -3 + 0j, 1 - 2j]), np.array([0.5 + 0j])],
            "sampled": [np.array([-1 + 0j, -2 + 0j]), np.array([-0.25 + 0.125j, -0.25 - 0.125j])],
        },
        "C": {"continuous": [None, np.array([-4 + 1j, -4 - 1j])], "sampled": [None, np.array([-2 + 0j])]},
    }
    sw.stable = {
        "gyro": {"continuous": [False, False], "sampled": [True, True]},
        "C": {"continuous": [None, True], "sampled": [None, True]},
    }
    sw.growth = {
        "gyro": {"continuous": [1.0, 0.5], "sampled": [-1.0, -0.25]},
        "C": {"continuous": [None, -4.0], "sampled": [None, -2.0]},
    }
    sw.boundaries = {"gyro": {"continuous": None, "sampled": None}, "C": {"continuous": 0.75, "sampled": 0.8}}
    return sw


def test_a_sweep_record_has_its_fields_units_and_sorted_pairs():
    rec = sweep_record(_hand_sweep())
    assert rec["speeds_mps"] == [0.3, 1.25] and rec["period_s"] == 0.02 and rec["v_min_mps"] == 0.5
    assert rec["eigenvalue_units"] == "1/s (sampled: log(z) / T)"
    # only the loops swept, each with the controller and eps_d of SWEEP_LOOPS
    assert rec["loops"] == {
        "C": {"controller": "C", "eps_d": None},
        "gyro": {"controller": "gyro", "eps_d": None},
    }
    assert set(rec["series"]) == {"C", "gyro"}
    g = rec["series"]["gyro"]
    assert set(g) == {"continuous", "sampled"}
    assert g["continuous"]["eigenvalues"] == [[[-3.0, 0.0], [1.0, -2.0], [1.0, 2.0]], [[0.5, 0.0]]]
    assert g["sampled"]["eigenvalues"] == [[[-2.0, 0.0], [-1.0, 0.0]], [[-0.25, -0.125], [-0.25, 0.125]]]
    assert g["continuous"]["stable"] == [False, False] and g["sampled"]["max_growth_per_s"] == [-1.0, -0.25]
    c = rec["series"]["C"]
    assert c["continuous"]["eigenvalues"] == [None, [[-4.0, -1.0], [-4.0, 1.0]]]
    assert c["continuous"]["stable_above_mps"] == 0.75 and c["sampled"]["stable_above_mps"] == 0.8
    assert c["sampled"]["stable"] == [None, True] and c["continuous"]["max_growth_per_s"] == [None, -4.0]
    assert json.loads(json.dumps(rec)) == rec
    eps0 = EigSweep(np.array([1.0]), 0.01, 0.5)
    eps0.eigenvalues = {"Cbar_eps0": {"continuous": [None], "sampled": [None]}}
    eps0.stable = eps0.growth = {"Cbar_eps0": {"continuous": [None], "sampled": [None]}}
    eps0.boundaries = {"Cbar_eps0": {"continuous": None, "sampled": None}}
    assert sweep_record(eps0)["loops"] == {"Cbar_eps0": {"controller": "Cbar", "eps_d": 0.0}}
    assert [n for n, _, _ in SWEEP_LOOPS if n == "Cbar_eps0"]


def test_write_sweep_writes_the_record_and_one_csv_row_per_eigenvalue(tmp_path):
    sw = _hand_sweep()
    out = tmp_path / "a" / "b"  # made, parents too
    paths = write_sweep(sw, out)
    assert paths == {"json": out / "eigs.json", "csv": out / "eigs.csv"}
    text = paths["json"].read_text()
    assert text.endswith("}\n") and json.loads(text) == sweep_record(sw)
    assert text.startswith('{\n "speeds_mps"')  # indent=1
    with paths["csv"].open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows == [
        ["loop", "kind", "speed_mps", "index", "re_per_s", "im_per_s", "stable"],
        ["gyro", "continuous", "0.3", "0", "-3", "0", "0"],
        ["gyro", "continuous", "0.3", "1", "1", "-2", "0"],
        ["gyro", "continuous", "0.3", "2", "1", "2", "0"],
        ["gyro", "continuous", "1.25", "0", "0.5", "0", "0"],
        ["gyro", "sampled", "0.3", "0", "-2", "0", "1"],
        ["gyro", "sampled", "0.3", "1", "-1", "0", "1"],
        ["gyro", "sampled", "1.25", "0", "-0.25", "-0.125", "1"],
        ["gyro", "sampled", "1.25", "1", "-0.25", "0.125", "1"],
        ["C", "continuous", "1.25", "0", "-4", "-1", "1"],
        ["C", "continuous", "1.25", "1", "-4", "1", "1"],
        ["C", "sampled", "1.25", "0", "-2", "0", "1"],
    ]
    # ten significant digits, not Python's repr
    sw.eigenvalues["C"]["sampled"][1] = np.array([-1 / 3 + 2 / 3 * 1j])
    write_sweep(sw, out)
    last = paths["csv"].read_text().splitlines()[-1].split(",")
    assert last[4:6] == ["-0.3333333333", "0.6666666667"]


@pytest.mark.parametrize("which", ["eigenvalues", "stable"])
def test_write_sweep_refuses_a_list_that_is_not_one_entry_per_speed_before_writing(tmp_path, which):
    sw = _hand_sweep()
    getattr(sw, which)["C"]["sampled"] = getattr(sw, which)["C"]["sampled"][:1]
    got = (
        "1 eigenvalue sets and 2 stability" if which == "eigenvalues" else "2 eigenvalue sets and 1 stability"
    )
    with pytest.raises(ValueError, match=rf"^sweep C sampled: {got} flags for 2 speeds$"):
        write_sweep(sw, tmp_path / "out")
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------- one linearization


def test_a_sampled_record_is_the_linearization_with_its_units_and_range():
    rec = linearization_record(P2, G2, speed=2.1, controller="Cbar", period=0.01)
    lin = linearize_line(P2, G2, speed=2.1, controller="Cbar", period=0.01)
    assert rec["period_s"] == 0.01 and rec["method"] == lin.method
    assert rec["equilibrium"] == "straight line, tracking-error coordinates"
    assert rec["eigenvalue_units"] == "1/s (log(z) / T of the sampled loop)"
    np.testing.assert_allclose(rec["A_d"], lin.A_d)
    np.testing.assert_allclose(rec["K"], lin.K)
    assert rec["stable"] is lin.stable and rec["max_growth_per_s"] == lin.max_growth
    assert rec["neutral_modes"] == lin.neutral and rec["eps_d"] == P2.eps_d
    assert rec["gains"] == G2.to_dict() and rec["input_units"] == ["m/s^3", "rad/s", "rad/s"]
    r = rec["linear_range"]
    assert r["horizon_s"] == 5.0 and "d_0" in r["limits"] and r["limits"]["d_0"] == P2.eps_d
    finite = {k: v for k, v in r["roll_max_rad"].items() if v is not None}
    assert r["binding"] == min(finite, key=finite.get)
    for k, peak in r["peaks_per_rad_roll"].items():
        if peak > 1e-12:
            assert r["roll_max_rad"][k] == pytest.approx(r["limits"][k] / peak)
        else:
            assert r["roll_max_rad"][k] is None  # infinite: not a JSON number
    assert json.loads(json.dumps(rec)) == rec
    cont = linearization_record(P2, G2, speed=2.1, controller="C", period=None)
    assert cont["eigenvalue_units"] == "1/s" and cont["z_eigenvalues"] is None and cont["A_d"] is None


# --------------------------------------------------------------- linear range


@pytest.mark.parametrize("controller", ["gyro", "C"])
def test_the_sampled_linear_range_tends_to_the_continuous_one_as_the_period_shrinks(controller):
    # two integrations: the matrix exponential on a 0.2 ms grid, the sampled-data recursion
    cont = linear_range(linearize_line(P2, G2, speed=2.1, controller=controller), P2, G2)
    samp = linear_range(linearize_line(P2, G2, speed=2.1, controller=controller, period=5e-4), P2, G2)
    assert set(cont.peaks) == set(samp.peaks) == {"steer", "steer_rate", "pivot", "pivot_rate", "pivot_accel"}
    for key in ("steer", "steer_rate", "pivot", "pivot_rate"):
        assert samp.peaks[key] == pytest.approx(cont.peaks[key], rel=2e-2, abs=1e-9), key
    lim = cont.limits
    # f_wc^+(0) of Eq. (21): the pivot centred, where the bound is symmetric
    assert lim["pivot_rate"] == pytest.approx(pivot_rate_upper_bound(P2, 0.0))
    assert (
        lim["pivot_rate"] > pivot_rate_upper_bound(P2, 1.0)
        and lim["pivot"] == P2.phi_w_max
        and lim["pivot_accel"] == P2.gamma_w_max
    )
    assert lim["steer"] == P2.steer_max and lim["steer_rate"] == P2.steer_rate_max and "d_0" not in lim
    if controller == "gyro":
        assert (
            cont.peaks["steer"] == cont.peaks["steer_rate"] == 0.0
        )  # the gyro loop leaves the steering idle
        assert cont.roll_max["steer"] == math.inf and cont.peaks["pivot"] > 0
        # the sampled pivot acceleration counts the held rate's first step from 0, |u_0| / T,
        # which the continuous K_pivot A z leaves out
        roll = ERROR_STATE_NAMES.index("roll")
        u0 = abs(linearize_line(P2, G2, speed=2.1, controller="gyro").K[2, roll])
        assert samp.peaks["pivot_accel"] >= 0.5 * u0 / 5e-4 > 10 * cont.peaks["pivot_accel"]
    else:
        assert cont.peaks["pivot"] == cont.peaks["pivot_accel"] == 0.0 and cont.peaks["steer"] > 0
    assert cont.horizon == 5.0 and cont.binding == min(cont.roll_max, key=cont.roll_max.get)


def test_a_shorter_horizon_sees_no_larger_peaks():
    lin = linearize_line(P2, G2, speed=2.1, controller="gyro")
    long, short = linear_range(lin, P2, G2, horizon=5.0), linear_range(lin, P2, G2, horizon=0.05)
    assert short.horizon == 0.05
    for key, peak in short.peaks.items():
        assert peak <= long.peaks[key] * (1 + 1e-12)
    assert short.peaks["pivot"] < long.peaks["pivot"]  # the pivot has not swung far in 50 ms


def test_a_record_passes_every_option_to_the_linearization_and_its_range():
    p3 = P2.replace(steer_rate_max=4.0, eps_d=0.5, gamma_w_max=5.0)
    # the orbit gains and k_steer (the steering brought to zero) reach the gyro loop, v_min lets
    # C-bar run below 0.5 m/s
    orbit = OrbitGains(b=3.0, energy_rate=2.0, centering_rate=0.7)
    cases = [
        ({"controller": "gyro", "speed": 1.0, "period": None, "orbit": orbit}, {"orbit": orbit}),
        ({"controller": "gyro", "speed": 1.0, "period": None, "k_steer": 7.0}, {"k_steer": 7.0}),
        ({"controller": "Cbar", "speed": 0.4, "period": 0.01, "v_min": 0.3}, {"v_min": 0.3}),
    ]
    for kwargs, extra in cases:
        rec = linearization_record(p3, G2, **kwargs)
        lin = linearize_line(p3, G2, **kwargs)
        np.testing.assert_allclose(rec["A"], lin.A, atol=1e-12)
        if "v_min" not in extra:  # (without it, C-bar refuses 0.4 m/s)
            default = linearize_line(p3, G2, **{k: v for k, v in kwargs.items() if k not in extra})
            assert not np.allclose(lin.A, default.A)
        rng = linear_range(lin, p3, G2, v_min=kwargs.get("v_min", eigs.V_MIN))
        assert rec["linear_range"]["limits"] == rng.limits
        assert rec["linear_range"]["peaks_per_rad_roll"] == (
            None if rng.peaks is None else pytest.approx(rng.peaks)
        )
    rec = linearization_record(p3, G2, speed=2.1, controller="Cbar", period=None)
    lim = rec["linear_range"]["limits"]
    assert lim["steer_rate"] == 4.0 and lim["d_0"] == 0.5 and lim["pivot_accel"] == 5.0
    # C-bar's d_0 row is the EIC law's with these gains, not the default ones
    lin = linearize_line(p3, G2, speed=2.1, controller="Cbar")
    assert rec["linear_range"]["peaks_per_rad_roll"] == pytest.approx(linear_range(lin, p3, G2).peaks)
    other = linear_range(lin, p3, EicGains())
    assert other.peaks["d_0"] != pytest.approx(rec["linear_range"]["peaks_per_rad_roll"]["d_0"])
    # and the bike's (a default bike's law gives another d_0 row)
    assert linear_range(lin, P.replace(eps_d=0.5), G2).peaks["d_0"] != pytest.approx(other.peaks["d_0"])
    assert linear_range(lin, P.replace(eps_d=0.5), G2).peaks["d_0"] != pytest.approx(
        rec["linear_range"]["peaks_per_rad_roll"]["d_0"]
    )
    assert rec["A_note"].startswith("continuous-time closed loop dz/dt = A z + B w")
    assert "dz/dt = A z + B w" in rec["A_note"] and "additive actuation disturbance" in rec["A_note"]


def test_the_defaults_are_the_default_bike_gains_and_period(capsys):
    assert linearization_record(None, None, speed=1.0, controller="C", period=None) == linearization_record(
        BikebotParams(), EicGains(), speed=1.0, controller="C", period=None
    )
    sw = eig_sweep([0, 1], loops=(("open", "open", None),))
    assert sw.period == 0.01 and sw.speeds.dtype == float
    assert capsys.readouterr().err == ""  # no progress bar of its own: callers pass progress()
    want = eig_column(_payload("open", 0.01, [0.0, 1.0], p=P, g=EicGains()))
    assert sw.stable["open"]["sampled"] == want["stable"] and sw.growth["open"]["sampled"] == want["growth"]


def test_cbar_without_a_dead_band_has_no_d_0_limit():
    rec = linearization_record(P2.replace(eps_d=0.0), G2, speed=2.1, controller="Cbar", period=None)
    assert (
        "d_0" not in rec["linear_range"]["limits"] and "d_0" not in rec["linear_range"]["peaks_per_rad_roll"]
    )


@pytest.mark.parametrize("text", ["1:2", "nan", "1:inf:0.1", "1:2:3:4"])
def test_a_speed_range_that_is_not_three_finite_numbers_is_refused(text):
    with pytest.raises(ValueError, match=rf"^speed range {text!r} is not start:stop:step in m/s$"):
        parse_speed_range(text)


def test_a_speed_range_may_start_at_standstill():
    assert parse_speed_range("0:1:0.5").tolist() == [0.0, 0.5, 1.0]
    assert parse_speed_range("0").tolist() == [0.0]


def test_the_linear_range_peaks_are_those_of_an_independent_integration_per_radian():
    from scipy.integrate import solve_ivp

    lin = linearize_line(P2, G2, speed=2.1, controller="gyro")
    cbar = linearize_line(P, speed=2.1, controller="Cbar")  # its d_0 row reads the gains
    assert linear_range(cbar).peaks == linear_range(cbar, P, EicGains()).peaks
    r = linear_range(lin, horizon=2.0)  # the defaults: Table 1's bike and gains
    assert r.limits == linear_range(lin, BikebotParams(), EicGains(), horizon=2.0).limits
    z0 = np.zeros(9)
    z0[ERROR_STATE_NAMES.index("roll")] = 1.0  # one radian of initial roll
    sol = solve_ivp(lambda t, z: lin.A @ z, (0.0, 2.0), z0, rtol=1e-10, atol=1e-12, dense_output=True)
    Z = sol.sol(np.linspace(0.0, 2.0, 20001)).T
    assert r.peaks["pivot"] == pytest.approx(np.abs(Z[:, ERROR_STATE_NAMES.index("pivot")]).max(), rel=1e-6)
    assert r.peaks["pivot_rate"] == pytest.approx(np.abs(Z @ lin.K[2]).max(), rel=1e-6)


def test_an_unstable_loop_has_no_range_but_keeps_its_horizon_and_limits():
    lin = linearize_line(P, speed=0.6, controller="C")  # just below C's boundary: slow growth
    assert not lin.stable and 1e-9 < lin.max_growth < 1.0
    r = linear_range(lin, P, horizon=3.0)
    assert r.peaks is None and r.roll_max is None and r.binding is None
    assert r.horizon == 3.0 and r.limits["steer"] == P.steer_max and r.limits["pivot_accel"] == P.gamma_w_max
