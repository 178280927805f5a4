"""`gear-cosim stiffness`: CSV layout, PNG, fault file, errors."""

import json
import math

import numpy as np
import pytest

from cosim.cli import main


def read_csv(path):
    header = path.read_text().splitlines()[0]
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


def test_csv_layout(tmp_path, capsys):
    out = tmp_path / "k.csv"
    assert main(["stiffness", "--preset", "table2", "--fault", "healthy", "--points-per-mesh", "50",
                 "--csv", str(out)]) == 0
    header, data = read_csv(out)
    assert header.startswith("pinion_angle_rad,k_total_N_per_m")
    assert data.shape[0] == 19 * 50
    np.testing.assert_allclose(data[:, 0], np.arange(19 * 50) * 2 * math.pi / (19 * 50))
    assert data[0, 3] > 0  # angle 0 starts in double contact
    assert 2.95e8 <= data[:, 1].max() <= 3.35e8
    assert "k_max" in capsys.readouterr().out


def test_plot_and_fault(tmp_path):
    csv, png = tmp_path / "k.csv", tmp_path / "k.png"
    assert main(["stiffness", "--fault", "crack:50@3", "--points-per-mesh", "40", "--csv", str(csv),
                 "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    _, data = read_csv(csv)
    assert data[:, 1].min() < 1.6e8


def test_fault_file(tmp_path):
    f = tmp_path / "faults.json"
    f.write_text(json.dumps({"faults": [{"type": "broken", "tooth": 2},
                                        {"type": "crack", "tooth": 10, "c1_mm": 2.0}]}))
    csv = tmp_path / "k.csv"
    assert main(["stiffness", "--fault-file", str(f), "--points-per-mesh", "20", "--csv", str(csv)]) == 0
    _, data = read_csv(csv)
    from gearte_physics.faults import parse_fault
    from gearte_physics.presets import get_preset
    from gearte_physics.stiffness import mesh_stiffness

    expect = mesh_stiffness(get_preset("table2").pair, parse_fault(f.read_text(), "table2"), 20)
    np.testing.assert_allclose(data[:, 1], expect.k_total_N_per_m, rtol=1e-9)  # the file = the JSON text
    k_pair = data[:, 2:4]
    tooth = data[:, 4:6]
    assert np.all(k_pair[(tooth == 2) & (k_pair[:, ::-1] > 0)] == 0)  # broken: only the other pair carries


def test_rig_preset(tmp_path):
    csv = tmp_path / "k.csv"
    assert main(["stiffness", "--preset", "rig", "--fault", "double-crack", "--points-per-mesh", "10",
                 "--csv", str(csv)]) == 0
    assert read_csv(csv)[1].shape[0] == 500


@pytest.mark.parametrize("args, msg", [
    (["--fault", "crack:150"], "--fault 'crack:150': crack level must be in (0, 100] %, got 150"),
    (["--fault", "rust"], "--fault must be one of healthy, crack, pitting, broken, double-crack"),
    (["--fault", ""], "--fault must be one of healthy, crack, pitting, broken, double-crack"),
    (["--fault", "crack:nan"], "--fault 'crack:nan': crack level must be a finite number (percent), got 'nan'"),
    (["--fault", "broken@40"],
     "--fault must be <fault>@<tooth> with the tooth an integer in [0, 18] (pinion teeth), got 'broken@40'"),
    (["--preset", "rig", "--fault", "crack:50@99"],
     "--fault must be <fault>@<tooth> with the tooth an integer in [0, 49] (pinion teeth), got 'crack:50@99'"),
    (["--points-per-mesh", "1"], "--points-per-mesh must be an integer in [4, 20000], got 1"),
    (["--fault-file", ""], "--fault-file must be a path, got ''"),
])
def test_errors(args, msg, capsys, tmp_path):
    """One line naming the option as the user typed it (the fault's message named "fault", not --fault),
    exit 2, the --csv not written."""
    csv = tmp_path / "k.csv"
    assert main(["stiffness", *args, "--csv", str(csv)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"gear-cosim stiffness: error: {msg}" in err, err
    assert not csv.exists()


@pytest.mark.parametrize("text, msg", [
    (b"\xff\xfe", "--fault-file must be JSON text (UTF-8), got "),        # was the codec's message alone
    (b'{"faults": [{"type": "crack", "tooth": 0, "c1_mm": NaN}]}',          # was told in metres
     "faults[0].c1_mm must be a finite number in (0, 3.90508] mm (crack up to the centre line), got NaN"),
])
def test_fault_file_errors_name_the_option(tmp_path, capsys, text, msg):
    f = tmp_path / "f.json"
    f.write_bytes(text)
    assert main(["stiffness", "--fault-file", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and msg in err and "--fault-file" in err, err


def test_a_fault_file_with_a_byte_order_mark_is_read(tmp_path):
    """Editors on Windows write UTF-8 with a BOM; json refused it ("decode using utf-8-sig")."""
    plain, bom = tmp_path / "plain.json", tmp_path / "bom.json"
    obj = '{"label": "x", "faults": [{"type": "crack", "tooth": 3, "level_pct": 30}]}'
    plain.write_text(obj, encoding="utf-8")
    bom.write_bytes(b"\xef\xbb\xbf" + obj.encode())
    for f in (plain, bom):
        assert main(["stiffness", "--fault-file", str(f), "--csv", str(f.with_suffix(".csv"))]) == 0
    assert plain.with_suffix(".csv").read_bytes() == bom.with_suffix(".csv").read_bytes()


def test_an_empty_csv_path_is_refused_naming_it(tmp_path, capsys, monkeypatch):
    """``--csv ""`` (an unset shell variable) was the current folder: "--csv . is a folder, not a file"."""
    monkeypatch.chdir(tmp_path)
    assert main(["stiffness", "--csv", ""]) == 2
    assert capsys.readouterr().err == "gear-cosim stiffness: error: --csv must be a path, got ''\n"
    assert list(tmp_path.iterdir()) == []


def test_a_bad_fault_is_refused_without_importing_the_batch():
    """The refusal comes from `cosim.limits.fault_problem`, the one simulate uses, without the ~0.3 s
    import of `cosim.batch` that stiffness does not need."""
    import subprocess
    import sys

    code = ("import sys; from cosim.cli import main; rc = main(['stiffness', '--fault', 'rust']); "
            "print(rc, 'cosim.batch' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.stdout.split() == ["2", "False"], r.stdout + r.stderr
    assert r.stderr.startswith("gear-cosim stiffness: error: --fault must be one of"), r.stderr


@pytest.mark.parametrize("value, shown", [('"2"', '"2"'), ("true", "true"), ('[1, "x"]', '[1, "x"]')])
@pytest.mark.parametrize("how", ["--fault-file", "--fault"])
def test_a_fault_length_given_as_text_or_true_is_refused_naming_its_place(tmp_path, capsys, value, shown, how):
    """The fault model reads a fault JSON's numbers with float(), which takes "2" and true (a 1 mm crack)
    silently, though the tooth beside them must be a JSON integer; every number of the schema (keys in
    mm, degrees, percent) must be a JSON number (no key of the schema takes a list), refused naming its
    place (faults[0].c1_mm), its range on the preset and the option, before anything is computed or written."""
    fault = '{"faults": [{"type": "crack", "tooth": 3, "c1_mm": %s}]}' % value
    out = tmp_path / "k.csv"
    if how == "--fault-file":
        (tmp_path / "f.json").write_text(fault)
        argv = ["stiffness", "--fault-file", str(tmp_path / "f.json"), "--csv", str(out)]
    else:
        argv = ["stiffness", "--fault", fault, "--csv", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{how}" in err, err
    assert (f"faults[0].c1_mm must be a number in (0, 3.90508] mm (crack up to the centre line), got {shown} "
            "(a JSON number, not null, a text, true/false or a list)") in err, err
    assert not out.exists()
    assert main(["stiffness", "--fault", fault.replace(value, "2"), "--csv", str(out)]) == 0   # a number is taken
