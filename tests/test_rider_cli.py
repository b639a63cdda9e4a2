"""`bikebot simulate --model rider`: bad input exits 2 with a one-line message."""

import numpy as np
import pytest

from bikebot_drake.cli import main


def _csv(path, t, tau):
    np.savetxt(path, np.column_stack([t, tau]), delimiter=",", header="t_s,tau_h_Nm", comments="")
    return str(path)


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--trunk", "replay"], "needs a trunk torque series"),
        (["--scenario", "line"], "runs the '8' only"),
        (["--set", "m_h=500"], "m_h = 500.0 kg"),
        (["--radius", "-3"], "radius must be a finite number > 0"),
    ],
)
def test_rider_cli_bad_options(tmp_path, capsys, extra, match):
    argv = ["simulate", "--model", "rider", "--scenario", "figure8", "--out", str(tmp_path)]
    assert main(argv + extra) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and len(err.splitlines()) == 1, err


@pytest.mark.parametrize(
    "t, tau, match",
    [
        (np.arange(5) * 0.01, [0, 1, np.nan, 0, 0], "tau[2] is nan"),
        (np.array([0, 0.01, 0.03, 0.02, 0.04]), np.zeros(5), "not strictly increasing"),
        (np.array([0, 0.01, 0.02, 0.9, 0.91]), np.zeros(5), "gap of 0.88 s"),
    ],
)
def test_rider_cli_bad_trunk_series(tmp_path, capsys, t, tau, match):
    path = _csv(tmp_path / "tau.csv", t, tau)
    argv = ["simulate", "--model", "rider", "--scenario", "figure8", "--trunk", "replay"]
    assert main(argv + ["--trunk-series", path, "--out", str(tmp_path)]) == 2
    assert match in capsys.readouterr().err
