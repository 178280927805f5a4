"""Which FMU build runs: grid key ``fmu_build``, ``--fmu-build`` on simulate and batch, the native set
built and cached as the pythonfmu set is, every dataset recording its build, and a resume or merge
across builds treated as one with other FMUs."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import pytest

import gearte_native
from cosim import batch, fmus
from cosim import dataset as ds
from cosim.cli import main

GRID = {"fault": "healthy", "speed_rpm": 600, "load_Nm": 2, "duration_s": 0.02, "options": {"settle_s": 0.01}}


@pytest.fixture(scope="module")
def native_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("native") / "set"
    assert main(["build-fmu", "--native", "--out", str(out)]) == 0
    return out


def test_the_default_is_one_of_the_builds():
    assert fmus.DEFAULT_FMU_BUILD in fmus.FMU_BUILDS == ("native", "pythonfmu")


def test_grid_key_is_a_run_setting_not_a_parameter():
    plain = batch.expand_grid(GRID)
    native = batch.expand_grid({**GRID, "fault": ["healthy", "crack"], "baseline_seeds": [7], "fmu_build": "native"})
    assert [s.fmu_build for s in native] == ["native"] * 3 and plain[0].fmu_build is None
    assert native[0] == plain[0].replace(baseline_of=native[0].baseline_of) and "fmu_build" not in native[0].params()
    for bad in ("Native", "", ["native"], 1):
        with pytest.raises(batch.GridError, match=r"fmu_build must be one of native, pythonfmu, got "):
            batch.expand_grid({**GRID, "fmu_build": bad})


@pytest.mark.parametrize("command", ["simulate", "batch"])
def test_bad_fmu_build_is_one_line_exit_2_nothing_written(command, tmp_path, capsys):
    grid = tmp_path / "g.toml"
    grid.write_text('fault = "healthy"\nspeed_rpm = 600\n')
    out = tmp_path / ("run.csv" if command == "simulate" else "ds")
    args = ["--out", str(out), "--fmu-build", "pythonFMU"] + (["--grid", str(grid)] if command == "batch" else [])
    assert main([command, *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--fmu-build must be one of native, pythonfmu, got 'pythonFMU'" in err
    assert not out.exists()


def test_which_build_a_folder_holds(native_dir, fmu_dir, tmp_path):
    assert fmus.fmu_set_build(native_dir) == "native" and fmus.fmu_set_build(fmu_dir) == "pythonfmu"
    for name in gearte_native.MODELS:
        assert fmus.fmu_kind(native_dir / f"{name}.fmu") == "native"
    for name in gearte_native.NOT_YET_NATIVE:
        assert fmus.fmu_kind(native_dir / f"{name}.fmu") == "pythonfmu"
    mixed = tmp_path / "mixed"
    shutil.copytree(native_dir, mixed)
    shutil.copy(fmu_dir / f"{gearte_native.MODELS[0]}.fmu", mixed)
    with pytest.raises(ValueError, match=r"GearRig.ssp carries the native .*, the folder's .*\.fmu is the pythonfmu "
                                         r"one \(the SSP was written from other FMUs\): rebuild it"):
        fmus.fmu_set_build(mixed)
    (mixed / "GearRig.ssp").unlink()
    with pytest.raises(ValueError, match=r"holds a mix of native .* and pythonfmu .* FMUs: rebuild it"):
        fmus.fmu_set_build(mixed)
    with pytest.raises(ValueError, match=r"^--fmu-dir .* holds the pythonfmu FMUs, not the native ones asked for"):
        fmus.resolve_fmu_dir(fmu_dir, build="native")
    assert fmus.resolve_fmu_dir(native_dir, build="native") == native_dir == fmus.resolve_fmu_dir(native_dir)



def test_the_build_is_that_of_the_fmus_the_ssp_carries(native_dir, fmu_dir, tmp_path, capsys):
    """The run runs the FMUs inside GearRig.ssp: a folder holding the SSP alone is its build (as the
    docs say, --fmu-dir needs GearRig.ssp only), and an SSP written from the other build than the
    FMUs beside it is refused in one line (it once recorded the loose files' build: "native" for a
    run of the pythonfmu FMUs)."""
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(native_dir / "GearRig.ssp", alone)
    assert fmus.fmu_set_build(alone) == "native"
    assert set(fmus.ssp_fmu_kinds(alone / "GearRig.ssp")) == {"GearPair", "ServoMotor", "PowderBrake"}
    csv = tmp_path / "run.csv"
    assert main(["simulate", "--fmu-dir", str(alone), "--duration", "0.002", "--settle", "0", "--out", str(csv)]) == 0
    assert json.loads(csv.with_name("run.units.json").read_text())["fmu_build"] == "native"
    swapped = tmp_path / "swapped"
    shutil.copytree(native_dir, swapped)
    shutil.copy(fmu_dir / "GearRig.ssp", swapped)
    capsys.readouterr()
    assert main(["simulate", "--fmu-dir", str(swapped), "--duration", "0.002", "--out", str(tmp_path / "s.csv")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "GearRig.ssp carries the pythonfmu " in err and ".fmu is the native one" in err
    assert not (tmp_path / "s.csv").exists()

def test_native_set_is_cached_like_the_pythonfmu_set(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(fmus.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.delenv(fmus.FMU_DIR_ENV, raising=False)
    assert main(["build-fmu", "--native"]) == 0
    out = capsys.readouterr().out
    folder = fmus.cached_fmu_dir("native")
    assert folder.parent.name == "fmu-native" and folder != fmus.cached_fmu_dir("pythonfmu")
    assert f"GearRig: {folder / 'GearRig.ssp'} (SSP)" in out
    stamp = (folder / "GearRig.ssp").stat().st_mtime_ns
    assert fmus.resolve_fmu_dir(build="native") == folder and fmus.fmu_set_build(folder) == "native"
    assert (folder / "GearRig.ssp").stat().st_mtime_ns == stamp          # complete: not built again
    r = batch.run_batch(batch.expand_grid({**GRID, "fmu_build": "native"}), tmp_path / "ds", processes=False,
                        progress=False)                                   # the grid's build, from the cache
    m = _manifest(tmp_path / "ds")
    assert r.n_done == 1 and m["fmu_build"] == "native" and m["fmu_sha256"] == batch.fmu_checksums(folder)
    with pytest.raises(ValueError, match=r"^--fmu-dir .* holds the native FMUs, not the pythonfmu ones"):
        batch.run_batch(batch.expand_grid({**GRID, "fmu_build": "native"}), tmp_path / "ds2", fmu_dir=folder,
                        fmu_build="pythonfmu", processes=False, progress=False)   # the argument (CLI) wins



@pytest.mark.parametrize("part", ["writer", "linux64", "win64"])
def test_a_change_of_what_gearrig_fmu_is_made_of_is_a_new_cache_folder(part, tmp_path, monkeypatch):
    """GearRig.fmu is written into each cache folder beside GearRig.ssp by cosim/rig_fmu.py from its
    committed binaries; a change of either kept the cached folder, and so the old GearRig.fmu, for
    both builds."""
    from cosim import rig_fmu

    before = {b: fmus.version_key(b) for b in fmus.FMU_BUILDS}
    if part == "writer":
        copy = tmp_path / "rig_fmu.py"
        copy.write_bytes(Path(rig_fmu.__file__).read_bytes() + b"\n# changed\n")
        monkeypatch.setattr(rig_fmu, "__file__", str(copy))
    else:
        real = rig_fmu.binary_path
        changed = tmp_path / f"GearRig.{part}"
        changed.write_bytes((real(part).read_bytes() if real(part).is_file() else b"") + b"\0")
        monkeypatch.setattr(rig_fmu, "binary_path", lambda platform="linux64": changed if platform == part
                            else real(platform))
    fmus.version_key.cache_clear()
    try:
        after = {b: fmus.version_key(b) for b in fmus.FMU_BUILDS}
    finally:
        fmus.version_key.cache_clear()
    assert all(after[b] != before[b] for b in fmus.FMU_BUILDS), (before, after)

def _manifest(d: Path) -> dict:
    return json.loads((d / ds.MANIFEST_NAME).read_text())


def test_dataset_records_its_build_and_other_builds_are_other_fmus(native_dir, fmu_dir, tmp_path, caplog):
    """A native dataset says so (manifest and file meta, the native GUIDs); rerun on the pythonfmu set
    every scenario is rerun (one warning naming both builds); another grid's merge is refused in
    one line naming both; a manifest from before builds were recorded resumes on the same FMUs."""
    out = tmp_path / "ds"
    grid = batch.expand_grid({**GRID, "fmu_build": "native"})
    r = batch.run_batch(grid, out, fmu_dir=native_dir, processes=False, progress=False)
    assert (r.n_done, r.n_failed) == (1, 0), r.failed
    m = _manifest(out)
    meta = ds.read_meta(out / m["scenarios"][0]["file"])
    assert m["fmu_build"] == meta["fmu_build"] == "native"
    assert m["fmu_guids"]["ServoMotor"] == gearte_native.model_guid("ServoMotor") == meta["fmu_guids"]["ServoMotor"]
    assert set(m["fmu_sha256"]) == {"GearPair", "ServoMotor", "PowderBrake"}
    r = batch.run_batch(grid, out, fmu_dir=native_dir, processes=False, progress=False)
    assert r.n_kept == 1
    with pytest.raises(ValueError, match="holds the native FMUs, not the pythonfmu ones"):
        batch.run_batch(grid, out, fmu_dir=native_dir, fmu_build="pythonfmu", processes=False, progress=False)
    with caplog.at_level(logging.WARNING, logger="cosim.batch"):
        r = batch.run_batch(grid, out, fmu_dir=fmu_dir, fmu_build="pythonfmu", processes=False, progress=False)
    assert (r.n_kept, r.n_done) == (0, 1)
    assert "(the native FMUs then, the pythonfmu FMUs now): rerunning every scenario" in caplog.text
    assert _manifest(out)["fmu_build"] == "pythonfmu"
    other = batch.expand_grid({**GRID, "fault": "crack"})
    with pytest.raises(ValueError, match=r"^out: dataset .* holds 1 scenarios of another grid made with the "
                                         r"pythonfmu FMUs, this batch runs the native FMUs; write this grid"):
        batch.run_batch(other, out, fmu_dir=native_dir, processes=False, progress=False)
    m = _manifest(out)
    del m["fmu_build"]                      # as written before builds were recorded
    ds.write_manifest(out, m)
    r = batch.run_batch(grid, out, fmu_dir=fmu_dir, fmu_build="pythonfmu", processes=False, progress=False)
    assert r.n_kept == 1 and _manifest(out)["fmu_build"] == "pythonfmu"


def test_simulate_records_the_build(native_dir, tmp_path, capsys):
    csv = tmp_path / "run.csv"
    assert main(["simulate", "--fmu-dir", str(native_dir), "--fmu-build", "native", "--duration", "0.02",
                 "--settle", "0.01", "--out", str(csv)]) == 0
    assert json.loads(csv.with_name("run.units.json").read_text())["fmu_build"] == "native"


def test_a_native_set_with_every_fmu_native_builds_no_pythonfmu_one(fmu_dir, tmp_path, monkeypatch):
    """When every FMU has a native build (the native GearPair landed), the native set is those alone:
    no pythonfmu build is asked for (``build_all(only=[])`` would build every slave over them)."""
    import gearte_build
    from gearte_native import package

    names = [s.name for s in gearte_build.SLAVES]
    calls = []

    def all_native(out):
        out.mkdir(parents=True, exist_ok=True)
        return {n: Path(shutil.copy(fmu_dir / f"{n}.fmu", out)) for n in names}   # stand-ins for the files

    monkeypatch.setattr(package, "build_native_fmus", all_native)
    monkeypatch.setattr(gearte_build, "build_all", lambda *a, **kw: calls.append(kw) or {})
    paths = fmus.build_fmus(tmp_path / "set", build="native")
    assert calls == [] and set(paths) == {*names, "GearRig"} and (tmp_path / "set" / "GearRig.ssp").is_file()


def test_a_resume_that_names_no_build_runs_the_build_that_made_the_dataset(native_dir, fmu_dir, tmp_path,
                                                                           monkeypatch):
    """A dataset made with the pythonfmu FMUs, resumed with no build named (no option, no grid key, no
    folder), keeps its results: the resume runs the recorded build, not DEFAULT_FMU_BUILD (native), so
    changing the default never reruns a dataset. A new folder takes the default."""
    monkeypatch.delenv(fmus.FMU_DIR_ENV, raising=False)
    monkeypatch.setattr(fmus, "ensure_cached", lambda log=None, build=fmus.DEFAULT_FMU_BUILD: {
        "native": native_dir, "pythonfmu": fmu_dir}[build])
    grid = batch.expand_grid(GRID)
    out = tmp_path / "ds"
    r = batch.run_batch(grid, out, fmu_build="pythonfmu", processes=False, progress=False)
    assert r.n_done == 1 and _manifest(out)["fmu_build"] == "pythonfmu"
    r = batch.run_batch(grid, out, processes=False, progress=False)
    assert (r.n_kept, r.n_done) == (1, 1) and _manifest(out)["fmu_build"] == "pythonfmu"   # kept, not rerun
    r = batch.run_batch(grid, tmp_path / "new", processes=False, progress=False)
    assert r.n_done == 1 and _manifest(tmp_path / "new")["fmu_build"] == fmus.DEFAULT_FMU_BUILD


def test_a_folder_holding_only_the_ssp_records_the_fmus_it_carries(native_dir, tmp_path):
    """The FMUs a batch runs from a folder holding only GearRig.ssp are the ones the SSP carries: their
    checksums and GUIDs are recorded (equal to the loose files' of the build folder), so a resume from
    there tells other FMUs apart as from a full folder."""
    only = tmp_path / "ssp-only"
    only.mkdir()
    shutil.copy2(native_dir / "GearRig.ssp", only / "GearRig.ssp")
    assert batch.fmu_checksums(only) == batch.fmu_checksums(native_dir) != {}
    assert batch.fmu_guids(only) == batch.fmu_guids(native_dir) != {}
    out = tmp_path / "ds"
    r = batch.run_batch(batch.expand_grid(GRID), out, fmu_dir=only, processes=False, progress=False)
    assert r.n_done == 1 and _manifest(out)["fmu_sha256"] == batch.fmu_checksums(native_dir)
    r = batch.run_batch(batch.expand_grid(GRID), out, fmu_dir=native_dir, processes=False, progress=False)
    assert r.n_kept == 1                                   # the same FMUs, from the full folder


JSON_CRACK = json.dumps({"label": "crack-0.50mm", "faults": [{"type": "crack", "tooth": 0, "c1_mm": 0.5, "c2_mm": 0.0,
                                                              "inclination_deg": 90.0}]})


def test_json_faults_run_on_the_pythonfmu_build_when_no_build_is_named(native_dir, fmu_dir, tmp_path, monkeypatch,
                                                                        capsys):
    """The native GearPair parses only the fault grammar and the class form: a batch (and simulate) of
    JSON-form faults that names no build runs the pythonfmu FMUs, says so once on stderr and records
    it; one that asks for the native build is refused before anything is written, naming the fault
    form and the way out (instead of every scenario failing at initialisation)."""
    monkeypatch.delenv(fmus.FMU_DIR_ENV, raising=False)
    monkeypatch.setattr(fmus, "ensure_cached", lambda log=None, build=fmus.DEFAULT_FMU_BUILD: {
        "native": native_dir, "pythonfmu": fmu_dir}[build])
    grid = batch.expand_grid({**GRID, "fault": ["healthy", JSON_CRACK]})
    out = tmp_path / "ds"
    r = batch.run_batch(grid, out, processes=False, progress=False)
    assert (r.n_done, r.n_failed) == (2, 0), r.failed
    assert _manifest(out)["fmu_build"] == "pythonfmu"
    assert "1 scenario(s) give the fault in the JSON form, which only the pythonfmu GearPair parses" in \
        capsys.readouterr().err
    for kw in ({"fmu_build": "native"}, {"fmu_dir": native_dir}):
        with pytest.raises(ValueError, match=r"^fault: the native GearPair does not parse the JSON fault form "
                                             r"\(rig-crack-0\.50mm-.*\); run these with fmu_build = \"pythonfmu\""):
            batch.run_batch(grid, tmp_path / "refused", processes=False, progress=False, **kw)
        assert not (tmp_path / "refused").exists()
    grid_text = batch.expand_grid({**GRID, "fault": "crack:23@0"})      # the grammar: the default (native) build
    r = batch.run_batch(grid_text, tmp_path / "text", processes=False, progress=False)
    assert r.n_done == 1 and _manifest(tmp_path / "text")["fmu_build"] == fmus.DEFAULT_FMU_BUILD == "native"
    csv = tmp_path / "run.csv"
    assert main(["simulate", "--fault", JSON_CRACK, "--duration", "0.02", "--settle", "0.01", "--out", str(csv)]) == 0
    assert json.loads(csv.with_name("run.units.json").read_text())["fmu_build"] == "pythonfmu"
    assert main(["simulate", "--fault", JSON_CRACK, "--fmu-build", "native", "--duration", "0.02",
                 "--out", str(tmp_path / "no.csv")]) == 2
    err = capsys.readouterr().err
    assert "the native GearPair does not parse the JSON fault form" in err and "--fmu-build pythonfmu" in err
    assert not (tmp_path / "no.csv").exists()
