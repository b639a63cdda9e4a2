"""`bikebot roa --sos`: the rigorous certificate by default, its settings
in the store key, the fitted model labelled, bad options refused."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bikebot_drake.analysis import roa_study, sos, sos_gyro
from bikebot_drake.analysis.roa import RoaConfig, RoaResult
from bikebot_drake.analysis.roa_study import SosSettings

_ROA = ["roa", "--speeds", "2.0", "--grid", "3", "--horizon", "0.5", "--check", "0", "--jobs", "1",
        "--scheduler", "in-process"]  # fmt: skip


@pytest.mark.parametrize(
    "args, option",
    [
        (["--sos-model", "exact"], "--sos-model"),
        (["--sos-samples", "0"], "--sos-samples"),
        (["--sos-iterations", "-1"], "--sos-iterations"),
        (["--sos-extra-orders", "-1"], "--sos-extra-orders"),
        (["--sos-extra-orders", "9"], "--sos-extra-orders"),
        (["--sos-level-max", "0"], "--sos-level-max"),
        (["--sos-level-max", "nan"], "--sos-level-max"),
        (["--sos-remainder-form", "cubic"], "--sos-remainder-form"),
        (["--sos-scenario", "-5"], "--sos-scenario"),
        (["--sos-scenario", "100"], "--sos-scenario"),  # the scenario estimate is of the fitted model only
        (["--sos-samples", "many"], "--sos-samples"),
        (["--sos-weights", "yes"], "--sos-weights"),
        (["--sos-weights", "on", "--sos-remainder-form", "V"], "--sos-weights"),  # quartic only
        (["--sos-weights", "on", "--sos-extra-orders", "0"], "--sos-weights"),  # needs T5 - T3
        (["--sos-split", "pitch:1"], "--sos-split"),
        (["--sos-split", "steer"], "--sos-split"),
        (["--sos-split", "steer:0"], "--sos-split"),
        (["--sos-split", "steer,steer:1"], "--sos-split"),
        (["--sos-split", "steer:x"], "--sos-split"),
    ],
)
def test_bad_sos_options_exit_2_naming_the_option(args, option, capsys, tmp_path):
    from bikebot_drake import cli

    rc = cli.main(["roa", "--sos", *args, "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and option in err
    assert not (tmp_path / "items").exists()  # refused before any work


def _fake_certificate(calls):
    """A stand-in for rigorous_eic_certificate (seconds instead of minutes):
    records its settings and returns a set of the right shape."""

    def fake(
        cfg, *, iterations, samples, seed, region, level_max, form, extra_orders, weights, direction_split
    ):
        calls.append({"speed": cfg.speed, "extra_orders": extra_orders, "form": form, "samples": samples,
                      "weights": weights, "direction_split": direction_split})  # fmt: skip
        scale = np.array([0.3, 0.3, 0.17, 0.6, 0.5, 0.17, math.radians(5), math.radians(20)])
        P = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 4.0, 1.0])
        P[6, 7] = P[7, 6] = 1.0
        roll = math.degrees(math.sqrt(0.01 * np.linalg.inv(P)[6, 6]) * scale[6])
        return {"certified": True, "level": 0.01, "P": P.tolist(), "scale": scale.tolist(),
                "certified_roll_halfwidth_deg": roll,
                "certified_area_fraction": None, "validation_failures": 0, "validation_samples": samples,
                "certificate_seconds": 0.0}  # fmt: skip

    return fake


def _no_gyro_certificate(cfg, **kwargs):
    """A stand-in for the gyro's certificate (minutes): a record of none."""
    return {"model_kind": "taylor+remainder", "is_certificate": True, "certified": False, "rho": None,
            "note": "stand-in", "certified_roll_halfwidth_deg": None, "certified_area_fraction": None,
            "validation_failures": None, "validation_samples": None, "certificate_seconds": 0.0}  # fmt: skip


def test_store_never_reuses_a_certificate_made_under_other_settings(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(sos, "rigorous_eic_certificate", _fake_certificate(calls))
    monkeypatch.setattr(sos_gyro, "gyro_study_certificate", _no_gyro_certificate)
    run = lambda s: roa_study.run_roa_study(  # noqa: E731
        tmp_path,
        speeds=[2.0],
        grid=3,
        horizon=0.5,
        jobs=1,
        scheduler="in-process",
        check=0,
        certify=s,
        progress=False,
        figures=False,
        announce=lambda _: None,
    )
    base = SosSettings(samples=50)
    run(base)
    assert [c["extra_orders"] for c in calls] == [2]
    run(base)  # the same settings: the stored certificate
    assert len(calls) == 1
    for changed in (SosSettings(samples=50, extra_orders=1), SosSettings(samples=50, remainder_form="V"),
                    SosSettings(samples=60), SosSettings(samples=50, level_max=0.5),
                    SosSettings(samples=50, iterations=1), SosSettings(samples=50, seed=3),
                    SosSettings(samples=50, weights="off"), SosSettings(samples=50, split="steer:1"),
                    SosSettings(samples=50, split="none")):  # fmt: skip
        n = len(calls)
        s = run(changed)
        assert len(calls) == n + 1, changed  # recomputed, not reused
        cert = s["speeds"][0]["certificate"]
        assert cert["remainder_extra_orders"] == changed.extra_orders
        assert cert["remainder_form"] == changed.remainder_form
    n = len(calls)
    run(base)  # back to the first settings: its own stored item again
    assert len(calls) == n
    assert len(list((tmp_path / "items").glob("eic_*.json"))) == 10


def test_the_remainder_settings_reach_the_certificate(tmp_path, monkeypatch):
    """The default is the measured best recipe of docs/roa.md (row 9: weights
    and the yaw, speed, acceleration and steering directions cut at 0);
    --sos-weights auto drops the weights where they do not apply."""
    calls = []
    monkeypatch.setattr(sos, "rigorous_eic_certificate", _fake_certificate(calls))
    monkeypatch.setattr(sos_gyro, "gyro_study_certificate", _no_gyro_certificate)
    cases = (SosSettings(samples=5), SosSettings(samples=5, remainder_form="V"),
             SosSettings(samples=5, extra_orders=0), SosSettings(samples=5, weights="off", split="none"),
             SosSettings(samples=5, split="cross,roll_rate:2"))  # fmt: skip
    for i, settings in enumerate(cases):
        roa_study.run_roa_study(tmp_path / str(i), speeds=[2.0], grid=3, horizon=0.5, jobs=1,
                                scheduler="in-process", check=0, certify=settings, progress=False,
                                figures=False, announce=lambda _: None)  # fmt: skip
    assert [(c["weights"], c["direction_split"]) for c in calls] == [
        (True, ((2, 3, 4, 5), 1)),
        (False, ((2, 3, 4, 5), 1)),
        (False, ((2, 3, 4, 5), 1)),
        (False, None),
        (True, ((1, 7), 2)),
    ]


def test_certificate_fields_are_consistent_with_the_set(tmp_path, monkeypatch, capsys):
    """The JSON's slice extents, boundary and area come from P and the level
    (here a stand-in certificate): the area from the determinant equals the
    boundary polygon's (shoelace), the half-widths equal the polygon's
    extents, and the area fraction is that area over the map's recovered
    cells counted here."""
    from bikebot_drake import cli

    monkeypatch.setattr(sos, "rigorous_eic_certificate", _fake_certificate([]))
    monkeypatch.setattr(sos_gyro, "gyro_study_certificate", _no_gyro_certificate)
    out = tmp_path / "roa"
    rc = cli.main(
        [*_ROA, "--sos", "--sos-samples", "50", "--out", str(out), "--json", str(tmp_path / "r.json")]
    )
    assert rc == 0
    err = capsys.readouterr().err
    assert "roa: EIC at 2 m/s" in err and "roll half-width" in err and "taylor+remainder" in err
    s = json.loads((tmp_path / "r.json").read_text())
    (row,) = s["speeds"]
    cert = row["certificate"]
    assert cert["model_kind"] == "taylor+remainder" and cert["is_certificate"] is True
    assert cert["remainder_extra_orders"] == 2 and cert["remainder_form"] == "quartic"
    for key in ("certified_roll_halfwidth_deg", "certified_area_fraction", "certificate_seconds",
                "validation_failures", "validation_samples"):  # fmt: skip
        assert cert[key] is not None, key
    b = np.array(cert["boundary_deg"])
    shoelace = 0.5 * abs(np.dot(b[0, :-1], b[1, 1:]) - np.dot(b[1, :-1], b[0, 1:]))
    assert shoelace == pytest.approx(
        cert["certified_area_deg2_per_s"], rel=5e-3
    )  # 72-gon against the ellipse
    assert np.abs(b[0]).max() == pytest.approx(cert["certified_roll_halfwidth_deg"], rel=2e-3)
    roa = RoaResult.from_dict(
        json.loads(next((out / "items").glob("eic_*.json")).read_text())["result"]["roa"]
    )
    cell = math.degrees(roa.rolls[1] - roa.rolls[0]) * math.degrees(roa.roll_rates[1] - roa.roll_rates[0])
    assert cert["certified_area_fraction"] == pytest.approx(
        cert["certified_area_deg2_per_s"] / (roa.recovered.sum() * cell), rel=1e-12
    )
    assert row["certified_rho"] == 0.01
    figs = [f for f in s["figures"] if "sos_eic_2_00mps" in f]
    assert figs and all((out / f).stat().st_size > 0 for f in figs)


def test_fitted_model_is_labelled_not_a_certificate(monkeypatch):
    monkeypatch.setattr(
        sos, "certify_item", lambda cfg, **kw: {"rho": 1.0, "certified_roll_halfwidth_deg": 0.4}
    )
    cfg = RoaConfig(speed=2.0, grid=3)
    out = roa_study.certify_study_item(cfg, SosSettings(model="fitted"), region=None)
    assert out["model_kind"] == "fitted" and out["is_certificate"] is False
    assert "NOT A CERTIFICATE" in out["note"]
    row = roa_study._item_row({"roa": {"area_deg2_per_s": 1.0, "fraction": 0.5}, "certificate": out})
    assert row["certified_rho"] is None and row["fitted_rho_not_a_certificate"] == 1.0
    assert "NOT A CERTIFICATE" in roa_study.item_line(
        cfg, {"roa": {"area_deg2_per_s": 1.0}, "certificate": out}
    )
