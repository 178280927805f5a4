"""What a results page says made it (classifier.provenance): read from the datasets' manifests."""

import json

from classifier.provenance import made_with, made_with_text


def _manifest(folder, build, guid, scatters, version="0.1.0"):
    folder.mkdir()
    scen = [{"id": f"s{i}", "status": "done", "params": {"run_scatter": s}} for i, s in enumerate(scatters)]
    scen.append({"id": "failed", "status": "failed", "params": {"run_scatter": not scatters[0]}})
    m = {"schema": "gearte-dataset", "schema_version": 1, "project_version": version,
         "fmu_guids": {"GearPair": guid, "ServoMotor": "s-1"}, "fmu_build": build, "scenarios": scen}
    (folder / "manifest.json").write_text(json.dumps(m))
    return folder


def test_made_with_reads_build_guids_and_scatter_of_the_finished_recordings(tmp_path):
    a = _manifest(tmp_path / "a", "native", "g-1", [True, True])
    b = _manifest(tmp_path / "b", "native", "g-1", [True])
    rec = made_with([a, b])
    assert rec["fmu_build"] == "native" and rec["gearte_version"] == "0.1.0"
    assert rec["fmu_guids"] == {"GearPair": ["g-1"], "ServoMotor": ["s-1"]}
    assert rec["run_scatter"] == "on" and rec["n_recordings"] == 3      # the failed scenario is not counted
    text = made_with_text(rec)
    assert "native FMUs" in text and "GearPair FMU g-1" in text and "scatter on" in text


def test_made_with_says_when_datasets_were_made_differently(tmp_path):
    a = _manifest(tmp_path / "a", "native", "g-1", [True])
    b = _manifest(tmp_path / "b", "pythonfmu", "g-2", [False])
    rec = made_with([a, b])
    assert rec["fmu_build"] == "native, pythonfmu"
    assert rec["fmu_guids"]["GearPair"] == ["g-1", "g-2"]
    assert rec["run_scatter"] == "mixed"
    assert "not recorded" in made_with_text(None)


def test_made_with_metas_reads_the_recordings_own_meta():
    from classifier.provenance import made_with_metas

    metas = [{"project_version": "0.1.0", "fmu_build": "native", "fmu_guids": {"GearPair": "g-1"},
              "params": {"run_scatter": s}} for s in (True, False)]
    rec = made_with_metas(metas)
    assert rec["fmu_build"] == "native" and rec["fmu_guids"] == {"GearPair": ["g-1"]}
    assert rec["run_scatter"] == "mixed" and rec["n_recordings"] == 2
    assert made_with_metas(metas[:1])["run_scatter"] == "on"


def test_recordings_of_no_fmu_and_of_before_builds_were_recorded(tmp_path):
    import json as _json

    folder = tmp_path / "old"
    folder.mkdir()
    m = {"schema": "gearte-dataset", "schema_version": 1, "project_version": "0.1.0",
         "fmu_guids": {"GearPair": "g-0"}, "scenarios": []}          # before builds were recorded
    (folder / "manifest.json").write_text(_json.dumps(m))
    assert made_with([folder])["fmu_build"] == "pythonfmu"
    m["fmu_guids"] = {}                                               # a scenario function's stand-in
    (folder / "manifest.json").write_text(_json.dumps(m))
    rec = made_with([folder])
    assert rec["fmu_build"] == "no FMU" and "no FMU (a scenario function's recordings)" in made_with_text(rec)
