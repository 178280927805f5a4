"""`gear-cosim simulate` writes a CSV with units and a Figure-24-like PNG."""

import json

import numpy as np
import pytest

from cosim import batch
from cosim.cli import main
from cosim.simulate_cli import units_sidecar_path


def _check_outputs(csv, png, n_rows):
    names = csv.read_text().splitlines()[0].split(",")
    assert names[0] == "time_s"
    for c in ("TE", "theta_in", "theta_out", "ay_p", "tau_in", "tau_load", "te_count_rad", "te_timed_rad", "encoder_in_counts"):
        assert c in names, c
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert table.shape == (n_rows, len(names)) and np.all(np.isfinite(table))
    side = json.loads(units_sidecar_path(csv).read_text())
    assert side["units"]["time_s"] == "s" and side["units"]["TE"] == "m" and side["units"]["ay_p"] == "m/s2"
    assert set(side["units"]) == set(names)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_simulate_writes_csv_units_and_png(tmp_path, monkeypatch):
    import cosim.rig

    monkeypatch.setattr(cosim.rig, "simulate_rig", batch.synthetic_rig)  # the stand-in: fast
    csv, png = tmp_path / "run.csv", tmp_path / "run.png"
    rc = main(["simulate", "--preset", "rig", "--fault", "crack", "--speed-rpm", "600", "--load-nm", "10",
               "--duration", "0.3", "--out", str(csv), "--plot", str(png)])
    assert rc == 0
    _check_outputs(csv, png, 3000)


def test_simulate_refuses_bad_values(tmp_path, capsys):
    assert main(["simulate", "--speed-rpm", "-5", "--out", str(tmp_path / "x.csv")]) == 2
    assert "--speed-rpm must be in (0, 6000] rpm, got -5" in capsys.readouterr().err


def test_simulate_real_rig(tmp_path, request):
    pytest.importorskip("cosim.rig")
    try:
        fmu_dir = request.getfixturevalue("fmu_dir")
    except pytest.FixtureLookupError:
        pytest.skip("no fmu_dir fixture in conftest.py yet")
    csv, png = tmp_path / "run.csv", tmp_path / "run.png"
    rc = main(["simulate", "--fault", "crack", "--load-nm", "10", "--duration", "0.1", "--settle", "0.05",
               "--fmu-dir", str(fmu_dir), "--out", str(csv), "--plot", str(png)])
    assert rc == 0
    _check_outputs(csv, png, 1000)
