"""Facts about the dataset format (cosim.dataset, docs/dataset.md)."""

import json

import numpy as np
import pytest

from cosim import dataset as ds

PARAMS = {"preset": "rig", "fault": "crack:30", "speed_rpm": 600, "load_Nm": 10, "duration_s": 2,
          "seed": 0}


def _arrays(n=100):
    t = np.arange(n) / 1e4
    return {"time_s": t, "te_m": np.sin(t), "encoder_in_counts": np.arange(n, dtype=np.int64)}


def test_params_label_and_id():
    p = ds.normalise_params(PARAMS)
    assert p["fault_class"] == "crack" and p["severity_pct"] == 30.0
    assert p["settle_s"] == 0.2 and p["step_s"] == 1e-4
    assert ds.scenario_id(p) == "rig-crack30-600rpm-10Nm-2s-seed0"
    assert ds.scenario_id({**p, "fault": "double-crack"}) == "rig-double-crack-600rpm-10Nm-2s-seed0"
    tooth = ds.scenario_id({**p, "fault": "crack:30@3"})
    assert tooth.startswith("rig-crack30-") and tooth != ds.scenario_id(p)
    assert ds.fault_class("pitting:50@2") == "pitting" and ds.fault_severity_pct("broken") is None


def test_round_trip_and_plain_numpy(tmp_path):
    p = ds.normalise_params(PARAMS)
    meta = ds.scenario_meta(p, units={"te_m": "m"}, fmu_guids={"GearPair": "{x}"})
    path = tmp_path / ds.scenario_relpath(ds.scenario_id(p))
    sha = ds.write_scenario(path, _arrays(), meta)
    assert sha == ds.sha256_file(path)
    sc = ds.read_scenario(path, sha256=sha)
    for k, v in _arrays().items():
        np.testing.assert_array_equal(sc[k], v)
        assert sc[k].dtype == v.dtype
    assert sc.label == "crack" and sc.fs_hz == 1e4 and sc.meta["fmu_guids"] == {"GearPair": "{x}"}
    # readable without this project
    with np.load(path, allow_pickle=False) as z:
        meta2 = json.loads(str(z["meta_json"]))
        assert meta2["schema_version"] == 1 and z["te_m"].shape == (100,)
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary files left


def test_writing_is_deterministic(tmp_path):
    meta = ds.scenario_meta(PARAMS)
    a = ds.write_scenario(tmp_path / "a.npz", _arrays(), meta)
    b = ds.write_scenario(tmp_path / "b.npz", _arrays(), meta)
    assert a == b


def test_checksum_detects_a_changed_file(tmp_path):
    path = tmp_path / "s.npz"
    sha = ds.write_scenario(path, _arrays(), ds.scenario_meta(PARAMS))
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ds.DatasetError, match="sha256"):
        ds.read_scenario(path, sha256=sha)


def test_missing_channel_and_wrong_version_are_clear_errors(tmp_path):
    path = tmp_path / "s.npz"
    ds.write_scenario(path, _arrays(), ds.scenario_meta(PARAMS))
    with pytest.raises(ds.DatasetError, match="accel_V"):
        ds.read_scenario(path, channels=["te_m", "accel_V"])
    meta = ds.scenario_meta(PARAMS)
    meta["schema_version"] = 2
    ds.write_scenario(path, _arrays(), meta)
    with pytest.raises(ds.DatasetError, match="schema_version must be 1"):
        ds.read_scenario(path)


def test_manifest_round_trip_and_verification(tmp_path):
    m = ds.new_manifest(fmu_guids={"GearPair": "{g}"})
    p = ds.normalise_params(PARAMS)
    sid = ds.scenario_id(p)
    sha = ds.write_scenario(tmp_path / ds.scenario_relpath(sid), _arrays(), ds.scenario_meta(p))
    m["scenarios"].append(ds.scenario_entry(p, "done", sha256=sha, wall_s=0.1))
    m["scenarios"].append(ds.scenario_entry({**p, "seed": 1}, "failed", error="DivergenceError: boom"))
    ds.write_manifest(tmp_path, m)
    back = ds.read_manifest(tmp_path)
    assert back["project_version"] and back["scenarios"][0]["file"] == ds.scenario_relpath(sid)
    assert back["scenarios"][1]["error"] == "DivergenceError: boom" and back["scenarios"][1]["file"] is None
    assert ds.verify_dataset(tmp_path) == []
    scs = ds.load_dataset(tmp_path, channels=["te_m"], fault_class="crack")
    assert len(scs) == 1 and list(scs[0].arrays) == ["te_m"]
    (tmp_path / ds.scenario_relpath(sid)).write_bytes(b"partial")
    assert ds.verify_dataset(tmp_path) and not ds.verify_entry(tmp_path, back["scenarios"][0])


def test_manifest_with_another_schema_version_is_refused(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps({"schema": "gearte-dataset", "schema_version": 9,
                                                         "scenarios": []}))
    with pytest.raises(ds.DatasetError, match="schema_version must be 1, got 9"):
        ds.read_manifest(tmp_path)
    with pytest.raises(ds.DatasetError, match="no manifest.json"):
        ds.read_manifest(tmp_path / "nowhere")


def test_stale_temporary_files_are_removed(tmp_path):
    (tmp_path / f".x.npz{ds.TMP_MARK}abc").write_bytes(b"half")
    (tmp_path / "keep.npz").write_bytes(b"x")
    assert [p.name for p in ds.remove_stale_tmp(tmp_path)] == [f".x.npz{ds.TMP_MARK}abc"]
    assert [p.name for p in tmp_path.iterdir()] == ["keep.npz"]
