"""Facts about batches: grid validation, parallel runs, failures, Dask, resume after SIGKILL."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cosim import batch
from cosim import dataset as ds

HERE = Path(__file__).resolve().parent
SYNTH = "cosim.batch:synthetic_rig"


# stand-in scenario functions (referenced as "test_batch:<name>" so spawned workers can import them)
def flaky_rig(**kw):
    """synthetic_rig, except that a load of 5 N·m raises and a load of 7 N·m kills its process."""
    if kw["load_Nm"] == 5.0:
        raise FloatingPointError("diverged on purpose")
    if kw["load_Nm"] == 7.0:
        os._exit(3)
    return batch.synthetic_rig(**kw)


def slow_rig(**kw):
    time.sleep(0.4)
    return batch.synthetic_rig(**kw)


def _grid(**over):
    g = {"preset": "rig", "fault": ["healthy", "crack"], "speed_rpm": 600.0, "load_Nm": [0.0, 10.0],
         "duration_s": 0.1, "seed": 0}
    g.update(over)
    return g


# ---------------------------------------------------------------------------------------------------
# grid


def test_grid_crosses_every_key():
    sc = batch.expand_grid(_grid(seed=[0, 1], fault=["healthy", "crack:30", "double-crack"]))
    assert len(sc) == 3 * 2 * 2
    assert {s["fault_class"] for s in sc} == {"healthy", "crack", "double-crack"}
    assert {s["severity_pct"] for s in sc} == {None, 30.0}
    assert all(s["settle_s"] == 0.2 and s["step_s"] == 1e-4 and s["encoder_ppr"] == 10_000 for s in sc)


def test_grid_errors_name_every_bad_key_at_once():
    bad = _grid(fault=["healthy", "crak"], speed_rpm=-600, seed=[0, -1], load_nm=3,
                options={"settle_s": -1, "stepsize": 1e-4})
    with pytest.raises(batch.GridError) as e:
        batch.expand_grid(bad)
    msg = str(e.value)
    for needle in ("fault[1]", "crak", "speed_rpm must be in (0, 6000] rpm, got -600", "seed[1]",
                   "load_nm: unknown grid key (did you mean 'load_Nm'?)", "options.settle_s",
                   "options.stepsize: unknown option (did you mean 'step_s'?)"):
        assert needle in msg, (needle, msg)


@pytest.mark.parametrize("over, needle", [
    ({"preset": "nope"}, "preset must be one of"),
    ({"fault": []}, "fault must be a value or a non-empty list"),
    ({"duration_s": 0.0}, "duration_s must be in (0, 3600] s"),
    ({"duration_s": 5e-4}, "at least 10 steps"),
    ({"fault": ["crack", "crack"]}, "same scenario"),
    ({"options": {"step_s": 1.0}}, "options.step_s must be in [1e-06, 0.001] s"),
    ({"fault": "crack:500"}, "fault (preset rig) = 'crack:500'"),
    ({"options": {"encoder_ppr": 0}}, "options.encoder_ppr must be an integer"),
])
def test_grid_error_cases(over, needle):
    with pytest.raises(batch.GridError, match=None) as e:
        batch.expand_grid(_grid(**over))
    assert needle in str(e.value)


def test_grid_without_speed_is_refused():
    g = _grid()
    del g["speed_rpm"]
    with pytest.raises(batch.GridError, match="speed_rpm: required"):
        batch.expand_grid(g)


def test_load_grid_toml(tmp_path):
    f = tmp_path / "grid.toml"
    f.write_text('preset = "rig"\nfault = ["healthy", "broken"]\nspeed_rpm = 600\nload_Nm = [0, 10]\n'
                 'duration_s = 0.5\nseed = [0, 1, 2]\n[options]\nsettle_s = 0.1\n')
    sc = batch.load_grid(f)
    assert len(sc) == 12 and sc[0]["settle_s"] == 0.1
    f.write_text("fault = [\n")
    with pytest.raises(batch.GridError, match="not valid TOML"):
        batch.load_grid(f)


# ---------------------------------------------------------------------------------------------------
# running


def _check_intact(out: Path, n_done: int):
    m = ds.read_manifest(out)
    assert sum(e["status"] == "done" for e in m["scenarios"]) == n_done
    assert ds.verify_dataset(out) == []
    assert not [p for p in out.rglob("*") if ds.TMP_MARK in p.name]
    return m


def test_scenario_file_has_the_documented_channels(tmp_path):
    sc = batch.expand_grid(_grid(fault="crack", load_Nm=10.0, duration_s=0.2,
                                 options={"encoder_errors": False}))
    r = batch.run_batch(sc, tmp_path, scenario=SYNTH, progress=False, processes=False)
    assert r.n_done == 1
    s = ds.load_dataset(tmp_path)[0]
    for c in ("time_s", "te_m", "theta_in_rad", "ay_p_m_per_s2", "encoder_in_counts", "encoder_out_counts",
              "te_count_rad", "te_timed_rad", "accel_time_s", "accel_V", "accel_m_per_s2"):
        assert c in s.arrays, c
        assert s.meta["units"][c] == ds.UNITS[c]
    assert s["encoder_in_counts"].dtype == np.int64 and s["time_s"][0] == 0.0
    assert len(s["time_s"]) == 2000 and len(s["accel_time_s"]) == 2048
    assert s.meta["fs_hz"] == 1e4 and s.meta["accel_fs_hz"] == 10240.0 and (s.meta["z1"], s.meta["z2"]) == (50, 150)
    # measured TE tracks the model's angular TE, same sign (TE = theta_in z1/z2 - theta_out = TE_angle)
    assert np.max(np.abs(s["te_count_rad"] - s["te_angle_rad"])) < 2e-4
    assert np.max(np.abs(s["te_timed_rad"] - s["te_angle_rad"])) < 2e-6
    m = ds.read_manifest(tmp_path)
    assert m["project_version"] and m["scenarios"][0]["params"]["load_Nm"] == 10.0
    # a finer encoder resolves the sub-count ripple better
    fine = batch.expand_grid(_grid(fault="crack", load_Nm=10.0, duration_s=0.2,
                                   options={"encoder_ppr": 10**6, "encoder_errors": False}))
    batch.run_batch(fine, tmp_path / "fine", scenario=SYNTH, progress=False, processes=False)
    f = ds.load_dataset(tmp_path / "fine")[0]
    assert f.meta["encoder_counts_per_rev"] == 4 * 10**6
    err = lambda sc: np.std(sc["te_count_rad"] - sc["te_angle_rad"])  # noqa: E731
    assert err(f) < err(s) / 20


def test_parallel_batch_with_failing_scenarios_keeps_the_others(tmp_path):
    sc = batch.expand_grid(_grid(fault="crack", load_Nm=[0.0, 5.0, 7.0, 10.0]))
    r = batch.run_batch(sc, tmp_path, workers=2, scenario="test_batch:flaky_rig", progress=False)
    assert (r.n_done, r.n_failed) == (2, 2)
    m = _check_intact(tmp_path, 2)
    by_load = {e["params"]["load_Nm"]: e for e in m["scenarios"]}
    assert by_load[5.0]["status"] == "failed" and "FloatingPointError: diverged on purpose" in by_load[5.0]["error"]
    assert by_load[7.0]["status"] == "failed" and "WorkerDied" in by_load[7.0]["error"]
    assert by_load[5.0]["file"] is None and by_load[5.0]["sha256"] is None
    for load in (0.0, 10.0):
        assert by_load[load]["status"] == "done"


def test_dask_local_cluster_with_two_worker_processes(tmp_path):
    distributed = pytest.importorskip("distributed")
    sc = batch.expand_grid(_grid(load_Nm=[0.0, 5.0, 10.0]))
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        r = batch.run_batch(sc, tmp_path, scheduler=cluster.scheduler_address,
                            scenario="test_batch:flaky_rig", progress=False)
    assert (r.n_done, r.n_failed) == (4, 2)
    m = _check_intact(tmp_path, 4)
    assert all("diverged on purpose" in e["error"] for e in m["scenarios"] if e["status"] == "failed")
    # the same data as the process pool would give (files are deterministic)
    r2 = batch.run_batch(sc, tmp_path / "again", workers=1, scenario="test_batch:flaky_rig",
                         progress=False, processes=False)
    assert {e["id"]: e["sha256"] for e in r2.entries} == {e["id"]: e["sha256"] for e in m["scenarios"]}


def test_rerun_keeps_finished_scenarios_and_redoes_damaged_ones(tmp_path):
    sc = batch.expand_grid(_grid())
    batch.run_batch(sc, tmp_path, scenario=SYNTH, progress=False, processes=False)
    m = ds.read_manifest(tmp_path)
    damaged, missing = m["scenarios"][0], m["scenarios"][1]
    (tmp_path / damaged["file"]).write_bytes(b"half a file")
    (tmp_path / missing["file"]).unlink()
    mtimes = {e["id"]: (tmp_path / e["file"]).stat().st_mtime_ns for e in m["scenarios"][2:]}
    r = batch.run_batch(sc, tmp_path, scenario=SYNTH, progress=False, processes=False)
    assert (r.n_kept, r.n_done) == (2, 4)
    m2 = _check_intact(tmp_path, 4)
    assert {e["id"]: e["sha256"] for e in m2["scenarios"]} == {e["id"]: e["sha256"] for e in m["scenarios"]}
    assert mtimes == {i: (tmp_path / ds.scenario_relpath(i)).stat().st_mtime_ns for i in mtimes}


def test_sigkill_mid_batch_then_rerun_completes_with_every_file_intact(tmp_path):
    grid = tmp_path / "grid.toml"
    grid.write_text('fault = ["healthy", "crack"]\nspeed_rpm = 600\nload_Nm = [0, 10]\nseed = [0, 1, 2]\n'
                    'duration_s = 0.2\n')
    out = tmp_path / "DATASET"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "cosim.cli", "batch", "--grid", str(grid), "--out", str(out),
           "--workers", "2", "--scenario", "test_batch:slow_rig", "--no-progress"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=open(tmp_path / 'err.txt', 'w'))
    try:
        deadline = time.time() + 60
        done = 0
        while time.time() < deadline and done < 2:
            time.sleep(0.05)
            try:
                done = sum(e["status"] == "done" for e in ds.read_manifest(out)["scenarios"])
            except (ds.DatasetError, OSError, json.JSONDecodeError, KeyError):
                pass
        assert done >= 2, "batch made no progress: " + (tmp_path / "err.txt").read_text()[-2000:]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    m = ds.read_manifest(out)  # the manifest survived the kill intact
    first = {e["id"]: e["sha256"] for e in m["scenarios"] if e["status"] == "done"}
    assert 2 <= len(first) < 12
    rerun = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=90)
    assert rerun.returncode == 0, rerun.stderr
    assert "kept from a previous run" in rerun.stdout
    m2 = _check_intact(out, 12)
    after = {e["id"]: e["sha256"] for e in m2["scenarios"]}
    assert all(after[i] == sha for i, sha in first.items())
    for e in m2["scenarios"]:
        ds.read_scenario(out / e["file"], sha256=e["sha256"])
    assert (out / "grid.toml").read_text() == grid.read_text()


def test_cli_reports_a_bad_grid_without_running(tmp_path, capsys):
    from cosim.cli import main

    grid = tmp_path / "grid.toml"
    grid.write_text('fault = "crak"\nspeed_rpm = 600\n')
    assert main(["batch", "--grid", str(grid), "--out", str(tmp_path / "D")]) == 2
    assert "crak" in capsys.readouterr().err
    assert not (tmp_path / "D").exists()


def test_real_rig_one_short_scenario(tmp_path, request):
    rig = pytest.importorskip("cosim.rig")
    try:
        fmu_dir = request.getfixturevalue("fmu_dir")
    except pytest.FixtureLookupError:
        pytest.skip("no fmu_dir fixture in conftest.py yet")
    sc = batch.expand_grid({"fault": "crack", "speed_rpm": 600.0, "load_Nm": 10.0, "duration_s": 0.05,
                            "options": {"settle_s": 0.05}})
    r = batch.run_batch(sc, tmp_path, fmu_dir=fmu_dir, progress=False, processes=False)
    assert r.n_done == 1, r.failed
    s = ds.load_dataset(tmp_path)[0]
    assert len(s["te_m"]) == 500 and np.all(np.isfinite(s["te_m"]))
    assert s["te_m"].mean() > 0  # loaded: teeth compressed
    # the encoders, at the shaft ends, measure the shaft ends' angular TE (same sign as TE_angle) to
    # within the quantisation and the mounting's once- and twice-per-revolution errors (zero mean over
    # whole pinion revolutions, not gear ones: 0.05 s is half a gear revolution, so allow its
    # eccentricity too); the shaft ends' TE is the gear bodies' TE_angle plus the couplings' twist
    count = 2 * np.pi / s.meta["encoder_counts_per_rev"]
    m = s.meta["encoder_mounting"]
    ecc_out = m["out"]["eccentricity_m"] / m["out"]["code_radius_m"]
    from gearte_physics.presets import get_preset
    rig_p = get_preset("rig")
    ratio = rig_p.pair.pinion.teeth / rig_p.pair.gear.teeth
    te_shaft = s["theta_in_rad"] * ratio - s["theta_out_rad"]
    assert s["te_angle_rad"].mean() > 0
    assert abs(s["te_count_rad"].mean() - te_shaft.mean()) < 1.5 * count + ecc_out
    assert abs(s["te_timed_rad"].mean() - te_shaft.mean()) < 1.5 * count + ecc_out
    twist = (s["tau_load_Nm"].mean() / rig_p.k_shaft_out_Nm_per_rad
             + s["tau_in_Nm"].mean() * ratio / rig_p.k_shaft_in_Nm_per_rad)
    assert abs((te_shaft.mean() - s["te_angle_rad"].mean()) / twist - 1) < 0.1
    m = ds.read_manifest(tmp_path)
    assert "GearPair" in m["fmu_guids"] and m["fmu_guids"]["GearPair"]
    assert s.meta["fmu_guids"] == m["fmu_guids"]
    # the size estimate the batch compares with the free disk space: its channels' samples exactly (an
    # FMU recording every channel of the tables), the meta and zip headers within FILE_OVERHEAD_BYTES
    est = batch.recording_bytes(0.05, ds.DEFAULT_STEP_S)
    assert sum(np.asarray(s[c]).nbytes for c in s.arrays) == est - batch.FILE_OVERHEAD_BYTES
    size = (tmp_path / m["scenarios"][0]["file"]).stat().st_size
    assert est - batch.FILE_OVERHEAD_BYTES < size <= est


def test_assembly_runout_option_makes_each_seed_an_assembly(tmp_path, request):
    """options.assembly_runout_um: seed-drawn eccentricities reach GearPair and show in TE at the
    shaft rates; another seed is another assembly; 0 (the default) changes nothing."""
    pytest.importorskip("cosim.rig")
    fmu_dir = request.getfixturevalue("fmu_dir")
    with pytest.raises(batch.GridError, match="options.assembly_runout_um"):
        batch.expand_grid({"fault": "healthy", "speed_rpm": 600.0, "options": {"assembly_runout_um": -1}})
    grid = {"fault": "healthy", "speed_rpm": 600.0, "load_Nm": 10.0, "duration_s": 0.3, "seed": [0, 1],
            "options": {"settle_s": 0.05, "assembly_runout_um": 20.0}}
    r = batch.run_batch(batch.expand_grid(grid), tmp_path, fmu_dir=fmu_dir, progress=False, processes=False)
    assert r.n_done == 2, r.failed
    a, b = ds.load_dataset(tmp_path)
    draws = [s.meta["assembly_runout"] for s in (a, b)]
    assert draws[0] == batch.assembly_runout(20.0, 0) and draws[0] != draws[1]
    for d in draws:
        assert 5e-6 <= d["runout_p"] <= 20e-6 and 5e-6 <= d["runout_g"] <= 20e-6
    # the pinion's eccentricity is a TE line at the pinion shaft rate (10 Hz) of about its size
    for s, d in zip((a, b), draws):
        te = s["te_m"] - s["te_m"].mean()
        t = s["time_s"]
        line_10hz = 2 * abs(np.mean(te * np.exp(-2j * np.pi * 10.0 * t)))
        assert 0.5 * d["runout_p"] < line_10hz < 1.5 * (d["runout_p"] + d["runout_g"])
    assert batch.assembly_runout(0.0, 3) == {}


def test_a_repeated_baseline_seed_is_refused_by_position():
    # [3, 3] was one baseline run silently; a repeated grid seed is refused, so is this
    grid = {"fault": "broken", "speed_rpm": 600, "duration_s": 0.1}
    with pytest.raises(batch.GridError, match=r"baseline_seeds\[2\] = 3 repeats baseline_seeds\[0\]"):
        batch.expand_grid({**grid, "baseline_seeds": [3, 4, 3]})
    scen = batch.expand_grid({**grid, "baseline_seeds": [3, 4]})
    assert sorted(p["seed"] for p in scen) == [0, 3, 4]


def test_a_scenario_module_in_the_working_directory_is_found(tmp_path, monkeypatch):
    # as `python -m` finds it; a console script's sys.path starts at its bin folder instead
    (tmp_path / "my_rig_here.py").write_text(
        "from cosim.batch import synthetic_rig\n\ndef run(**kw):\n    return synthetic_rig(**kw)\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    fn = batch.resolve_scenario("my_rig_here:run")
    out = fn(preset="rig", fault="broken", speed_rpm=600.0, load_Nm=0.0, duration_s=0.01, settle_s=0.0,
             step_s=1e-4)
    assert out["time_s"].size == 100
    before = list(sys.path)
    with pytest.raises(ValueError, match="module 'no_such_mod_here' cannot be imported"):
        batch.resolve_scenario("no_such_mod_here:run")
    assert sys.path == before


def test_specimen_numbers_beyond_int32_are_refused_by_name():
    """GearPair's specimen parameters are FMI Integers (int32): 2**31 would reach the FMU negative
    and fail every scenario at run time; the grid refuses it first, naming the key and the range."""
    ok = batch.expand_grid({"fault": "healthy", "speed_rpm": 600, "pinion_specimen": 2**31 - 1})
    assert ok[0]["pinion_specimen"] == 2**31 - 1
    for key in ("pinion_specimen", "gear_specimen", "mounting"):
        with pytest.raises(batch.GridError, match=key + r".*2147483647"):
            batch.expand_grid({"fault": "healthy", "speed_rpm": 600, key: 2**31})


def test_baseline_seeds_with_a_scatter_table_give_repeats_with_the_same_scatter():
    """`baseline_seeds` beside a ``[scatter]`` table crashed (TypeError: unhashable type: 'dict' in
    add_baselines): each scenario's repeats share its scatter magnitudes, so two scatter tables are two
    baselines and every baseline_of names a healthy repeat with the same magnitudes."""
    grid = {"fault": ["healthy", "broken"], "speed_rpm": 600, "duration_s": 0.1,
            "scatter": {"brake_fluctuation_rms_frac": 0.0}, "baseline_seeds": [3, 4]}
    scen = batch.expand_grid(grid)
    reps = [p for p in scen if not p.get("baseline_of")]
    assert sorted(p["seed"] for p in reps) == [3, 4]
    assert all(p["scatter"] == {"brake_fluctuation_rms_frac": 0.0} for p in scen)
    by_id = {ds.scenario_id(p): p for p in scen}
    for p in scen:
        if p.get("baseline_of"):
            b = by_id[p["baseline_of"]]
            assert b["fault_class"] == "healthy" and b["scatter"] == p["scatter"] and b["seed"] == 3
    # without the table the repeats differ in id from those with it (another measurement chain)
    plain = batch.expand_grid({k: v for k, v in grid.items() if k != "scatter"})
    assert not {ds.scenario_id(p) for p in plain} & set(by_id)


def test_cli_batch_with_baseline_seeds_and_scatter_runs(tmp_path):
    """The grid of the crash, through `gear-cosim batch` on the synthetic rig: exit 0, every scenario done."""
    grid = tmp_path / "grid.toml"
    grid.write_text('fault = ["healthy", "broken"]\nspeed_rpm = 600\nduration_s = 0.1\nseed = 0\n'
                    'baseline_seeds = [3, 4]\n[scatter]\nbrake_fluctuation_rms_frac = 0.0\n')
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "batch", "--grid", str(grid), "--out", str(tmp_path / "D"),
                        "--scenario", "cosim.batch:synthetic_rig", "--workers", "1"],
                       capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 0, r.stderr
    m = ds.read_manifest(tmp_path / "D")
    assert len(m["scenarios"]) == 4 and all(e["status"] == "done" for e in m["scenarios"])
