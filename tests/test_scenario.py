"""The one scenario value (`cosim.scenario.Scenario`) against datasets made before it existed.

``tests/data/dataset_main/`` is a dataset made by gearte's main before `Scenario` (MADE_BY.json): its
``grid.toml`` (a small grid through every normalisation branch: faults with a tooth index, a grade,
a specimen, tip relief, residual drag, baselines, ``[options]``, ``[scatter]``, ``[housing]``) run
with the synthetic rig (no FMUs), made by::

    from cosim import batch
    batch.run_batch(batch.load_grid("grid.toml"), "dataset_main", workers=1, processes=False,
                    scenario="cosim.batch:synthetic_rig", progress=False,
                    grid_text=open("grid.toml").read())
"""

from __future__ import annotations

import dataclasses
import json
import pickle
import platform
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim import batch
from cosim import dataset as ds
from cosim.scenario import Scenario

MAIN = Path(__file__).parent / "data" / "dataset_main"
MADE_BY = json.loads((MAIN / "MADE_BY.json").read_text())
SYNTH = "cosim.batch:synthetic_rig"


def _manifest(d: Path) -> dict:
    return json.loads((d / ds.MANIFEST_NAME).read_text())


def test_params_ids_and_order_are_those_of_the_main_dataset():
    """Every entry's params of the main-made dataset normalise to themselves (same keys, same order,
    same values) with the same id, and the grid gives exactly those scenarios again."""
    entries = _manifest(MAIN)["scenarios"]
    for e in entries:
        s = Scenario.from_params(e["params"])
        assert list(s.params()) == list(e["params"]) and s.params() == e["params"]
        assert s.id == e["id"] and s == e["params"] and hash(s) == hash(Scenario.from_params(s.params()))
        assert json.loads(s.to_json()) == e["params"]
    grid = batch.load_grid(MAIN / "grid.toml")
    assert all(isinstance(s, Scenario) for s in grid)
    assert sorted(s.id for s in grid) == sorted(e["id"] for e in entries)
    assert {s.id: s.params() for s in grid} == {e["id"]: e["params"] for e in entries}


def test_typed_fields_immutable_and_pickled_whole():
    s = batch.load_grid(MAIN / "grid.toml")[0]
    assert isinstance(s.speed_rpm, float) and isinstance(s.seed, int) and isinstance(s.encoder_errors, bool)
    assert dict(s.housing) == {"accel_sensitivity_V_per_m_per_s2": 0.005, "coupling": "one-way"}
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.seed = 3
    q = pickle.loads(pickle.dumps(s))
    assert q == s and q.id == s.id and q.params() == s.params() and q is not s
    p = s.params()
    p["housing"]["coupling"] = "two-way"     # a copy: the scenario does not change
    assert s["housing"]["coupling"] == "one-way"


def test_refusals_are_those_of_normalise_params():
    with pytest.raises(ValueError, match=r"^params must contain fault, seed$"):
        Scenario.from_params({"preset": "rig", "speed_rpm": 600, "load_Nm": 0, "duration_s": 1})
    base = {"preset": "rig", "speed_rpm": 600, "load_Nm": 0, "duration_s": 1, "seed": 0}
    with pytest.raises(ValueError, match=r"^fault severity must be a number after ':', got 'crack:x'$"):
        Scenario.from_params({**base, "fault": "crack:x"})
    with pytest.raises(ValueError, match="could not convert string to float"):
        ds.normalise_params({**base, "fault": "healthy", "load_Nm": "ten"})


def test_measured_recording_has_no_simulator_settings():
    s = Scenario.from_params({"preset": ds.MEASURED_PRESET, "fault": "healthy", "speed_rpm": 600, "load_Nm": 0,
                              "duration_s": 1, "seed": 0, "settle_s": 5, "accuracy_grade": 7})
    assert not set(ds.SIMULATOR_PARAMS) & set(s.params()) and s.settle_s is None and s.accuracy_grade is None
    assert Scenario.from_params(s.params()) == s


def _version_of_fixture(monkeypatch):
    """Scenario files record the project version: make this run's the one the fixture was made with."""
    new = ds.new_manifest
    monkeypatch.setattr(ds, "new_manifest", lambda *a, **kw: new(*a, **{**kw, "project_version":
                                                                      MADE_BY["project_version"]}))


def test_same_files_as_main_byte_for_byte(tmp_path, monkeypatch):
    """The grid run now writes the files main wrote. Their meta_json (what the scenario value feeds:
    params, id-keyed draws, sensor settings) is compared byte for byte always; the whole file too
    where numpy and the machine are those of the fixture: the arrays come from the same numpy
    operations in the same order as then, but another numpy build may round its transcendental
    functions differently in the last bit (then they must agree to 1e-12 relative)."""
    _version_of_fixture(monkeypatch)
    out = tmp_path / "now"
    r = batch.run_batch(batch.load_grid(MAIN / "grid.toml"), out, workers=1, processes=False,
                        scenario=SYNTH, progress=False)
    assert (r.n_done, r.n_failed) == (6, 0)
    same_numerics = np.__version__ == MADE_BY["numpy"] and platform.machine() == MADE_BY["machine"]
    main_entries = {e["id"]: e for e in _manifest(MAIN)["scenarios"]}
    now_entries = {e["id"]: e for e in _manifest(out)["scenarios"]}
    assert set(now_entries) == set(main_entries)
    for sid, e in main_entries.items():
        a, b = MAIN / e["file"], out / now_entries[sid]["file"]
        with zipfile.ZipFile(a) as za, zipfile.ZipFile(b) as zb:
            assert za.namelist() == zb.namelist()
            assert za.read("meta_json.npy") == zb.read("meta_json.npy"), sid
        assert {k: v for k, v in now_entries[sid].items() if k != "wall_s"} == \
            {k: v for k, v in e.items() if k != "wall_s"} or not same_numerics
        if same_numerics:
            assert a.read_bytes() == b.read_bytes(), sid
        else:
            x, y = ds.read_scenario(a), ds.read_scenario(b)
            assert sorted(x.arrays) == sorted(y.arrays), sid
            for ch in x.arrays:
                np.testing.assert_allclose(y.arrays[ch], x.arrays[ch], rtol=1e-12, atol=0, err_msg=f"{sid} {ch}")


def test_main_dataset_resumes_and_merges(tmp_path):
    """Rerunning main's grid into main's dataset keeps every scenario (nothing rerun, no file touched);
    another grid merges into it beside them; a changed file is rerun."""
    d = tmp_path / "ds"
    shutil.copytree(MAIN, d)
    before = {p.name: p.read_bytes() for p in (d / ds.SCENARIO_DIR).iterdir()}
    grid = batch.load_grid(MAIN / "grid.toml")
    r = batch.run_batch(grid, d, workers=1, processes=False, scenario=SYNTH, progress=False)
    assert (r.n_total, r.n_kept, r.n_done, r.n_failed) == (6, 6, 6, 0)
    assert {p.name: p.read_bytes() for p in (d / ds.SCENARIO_DIR).iterdir()} == before
    other = batch.expand_grid({"fault": "broken", "speed_rpm": 600, "duration_s": 0.001,
                               "options": {"settle_s": 0.001}})
    r = batch.run_batch(other, d, workers=1, processes=False, scenario=SYNTH, progress=False)
    assert (r.n_total, r.n_kept, r.n_done) == (7, 0, 7)
    assert ds.verify_dataset(d) == []
    victim = d / _manifest(MAIN)["scenarios"][0]["file"]
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    r = batch.run_batch(grid, d, workers=1, processes=False, scenario=SYNTH, progress=False)
    assert (r.n_kept, r.n_done) == (5, 7) and ds.verify_dataset(d) == []


def test_batch_normalises_nothing_after_the_grid(tmp_path, monkeypatch):
    """Once the grid is expanded, the batch (plan, workers, writer) never builds a scenario from a dict."""
    grid = batch.load_grid(MAIN / "grid.toml")
    calls = []
    original = Scenario.from_params.__func__

    def counting(cls, params):
        if not isinstance(params, Scenario):
            calls.append(params)
        return original(cls, params)

    monkeypatch.setattr(Scenario, "from_params", classmethod(counting))
    monkeypatch.setattr(Scenario, "of", classmethod(counting))
    r = batch.run_batch(grid, tmp_path / "ds", workers=1, processes=False, scenario=SYNTH, progress=False)
    assert r.n_done == 6 and calls == []
    r = batch.run_batch([s.params() for s in grid[:2]], tmp_path / "ds2", workers=1, processes=False,
                        scenario=SYNTH, progress=False)
    assert r.n_done == 2 and len(calls) == 2     # a caller's dicts: once each, at the edge
