"""Specimen-aware grids, datasets and the by-specimen split, on synthetic data."""

import numpy as np
import pytest

from cosim import batch
from cosim import dataset as ds
from classifier.splits import RecordingInfo, plan_windows

SYNTH = "cosim.batch:synthetic_rig"
FIVE = ("healthy", "crack", "pitting", "broken", "double-crack")


def _grid(**over):
    g = {"preset": "rig", "speed_rpm": 600.0, "load_Nm": 0.0, "duration_s": 0.1, "seed": 0}
    g.update(over)
    return g


# --------------------------------------------------------------------------- grids


def test_specimen_keys_default_cross_and_name_scenarios():
    (p,) = batch.expand_grid(_grid(fault="healthy"))
    assert {k: p[k] for k in ds.SPECIMEN_PARAMS} == {"accuracy_grade": 0, "pinion_specimen": 0,
                                                       "gear_specimen": 0, "mounting": 0}
    assert p["residual_drag_Nm"] == pytest.approx(0.3) and p["encoder_errors"] is True
    assert ds.scenario_id(p) == "rig-healthy-600rpm-0Nm-0.1s-seed0"          # defaults: no suffix
    sc = batch.expand_grid(_grid(fault="crack", accuracy_grade=7, pinion_specimen=[1, 2], mounting=[0, 4],
                                 residual_drag_Nm=[0.1, 0.3]))
    assert len(sc) == 2 * 2 * 2
    ids = {ds.scenario_id(s) for s in sc}
    assert "rig-crack-600rpm-0Nm-0.1s-seed0-g7-p1-m4-drag0.1Nm" in ids
    assert "rig-crack-600rpm-0Nm-0.1s-seed0-g7-p2" in ids
    assert len(ids) == len(sc)


def test_specimens_table_says_which_pinion_carries_which_fault():
    # the paper's situation: one pinion per class, each mounted once
    paper = batch.expand_grid(_grid(accuracy_grade=7, specimens=[
        {"fault": f, "pinion_specimen": i, "mounting": i} for i, f in enumerate(FIVE)]))
    assert [(s["fault_class"], s["pinion_specimen"], s["mounting"]) for s in paper] == \
        [(f, i, i) for i, f in enumerate(FIVE)]
    # the honest one: several pinions per class, crossed within each entry
    honest = batch.expand_grid(_grid(accuracy_grade=7, specimens=[
        {"fault": f, "pinion_specimen": [10 * i, 10 * i + 1, 10 * i + 2]} for i, f in enumerate(FIVE)]))
    assert len(honest) == 15
    assert {s["pinion_specimen"] for s in honest if s["fault_class"] == "broken"} == {30, 31, 32}
    assert all(s["accuracy_grade"] == 7 for s in honest)


@pytest.mark.parametrize("grid, needle", [
    (_grid(fault="healthy", accuracy_grade=13), "accuracy_grade must be an integer in [0, 12]"),
    (_grid(fault="healthy", pinion_specimen=-1), "pinion_specimen must be an integer in [0, 2147483647]"),
    (_grid(fault="healthy", mounting=1.5), "mounting must be an integer"),
    (_grid(fault="healthy", residual_drag_Nm=-0.1), "residual_drag_Nm must be in [0, 50] N·m"),
    (_grid(fault="healthy", specimens=[{"fault": "crack"}]), "fault: give it either at the top level"),
    (_grid(specimens=[{"pinion_specimen": 1}]), "specimens[0].fault: required"),
    (_grid(specimens=[{"fault": "crack", "pinion": 1}]), "specimens[0].pinion: unknown key"),
    (_grid(specimens=[{"fault": "crak"}]), "crak"),
    (_grid(specimens=[{"fault": "crack", "pinion_specimen": 1}, {"fault": "crack", "pinion_specimen": 1}]),
     "same scenario"),
    (_grid(fault="healthy", options={"encoder_errors": 1}), "options.encoder_errors must be true or false"),
])
def test_bad_specimen_grids_name_the_key(grid, needle):
    with pytest.raises(batch.GridError) as e:
        batch.expand_grid(grid)
    assert needle in str(e.value)


def test_specimen_keys_reach_the_gearpair_parameters_and_the_manifest(tmp_path):
    sc = batch.expand_grid(_grid(specimens=[{"fault": "crack", "pinion_specimen": 3, "gear_specimen": 2,
                                             "mounting": 5}], accuracy_grade=7))
    assert batch.gear_parameters(sc[0]) == {"accuracy_grade": 7, "pinion_specimen": 3, "gear_specimen": 2,
                                            "mounting": 5}
    seen = {}

    def spy(**kw):
        seen.update(kw)
        return batch.synthetic_rig(**kw)

    r = batch.run_batch(sc, tmp_path, scenario=spy, progress=False, processes=False)
    assert r.n_done == 1, r.failed
    for k, v in batch.gear_parameters(sc[0]).items():
        assert seen[k] == v                           # passed to GearPair under the same names
    assert seen["residual_drag_Nm"] == pytest.approx(0.3)
    m = ds.read_manifest(tmp_path)
    e = m["scenarios"][0]
    assert (e["params"]["accuracy_grade"], e["params"]["pinion_specimen"], e["params"]["mounting"]) == (7, 3, 5)
    s = ds.load_dataset(tmp_path)[0]
    assert s.meta["gear_parameters"]["gear_specimen"] == 2
    enc_in, enc_out = batch.sensors.encoder_mountings(5)
    assert s.meta["encoder_mounting"]["in"] == enc_in.to_dict()


def test_an_fmu_without_the_specimen_parameters_refuses_non_default_values():
    known = {"preset", "fault", "mu"}                 # today's GearPair: no specimen parameters
    assert batch.gate_gear_parameters({"accuracy_grade": 0, "pinion_specimen": 0, "gear_specimen": 0,
                                       "mounting": 0}, known) == {}
    with pytest.raises(ValueError, match="accuracy_grade = 7: this GearPair.fmu has no parameter"):
        batch.gate_gear_parameters({"accuracy_grade": 7, "pinion_specimen": 0, "gear_specimen": 0,
                                    "mounting": 0}, known)
    full = known | set(ds.SPECIMEN_PARAMS)
    g = {"accuracy_grade": 7, "pinion_specimen": 1, "gear_specimen": 2, "mounting": 3}
    assert batch.gate_gear_parameters(g, full) == g


def test_real_rig_specimens_reach_the_gearpair_fmu_and_their_geometry_sets_te(tmp_path, fmu_dir):
    """On the real FMUs, two grade-7 rig scenarios that differ only in `pinion_specimen` (600 rpm,
    10 N·m, 0.05 s): each records its gear parameters, and the difference of their TE follows the
    difference of the two pinions' rigid transmission errors (-max_j e_j of their drawn geometry at
    the recorded pinion angle; docs/physics.md, "Manufacturing errors"): at this load the errors are
    tens of µm against a deflection of about 1 µm. Measured: correlation 0.93, residual 0.36 of the
    TE difference's RMS (about 60 µm peak to peak)."""
    from gearte_physics.pair_errors import excitation_table, rigid_transmission_error_m
    from gearte_physics.presets import get_preset

    assert set(ds.SPECIMEN_PARAMS) <= batch.fmu_parameter_names(fmu_dir / "GearPair.fmu")
    sc = batch.expand_grid({"preset": "rig", "fault": "healthy", "speed_rpm": 600.0, "load_Nm": 10.0,
                            "duration_s": 0.05, "accuracy_grade": 7, "pinion_specimen": [1, 2], "seed": 0})
    r = batch.run_batch(sc, tmp_path, fmu_dir=fmu_dir, progress=False, processes=False)
    assert r.n_done == 2, r.failed
    pair = get_preset("rig").pair
    te, rigid = {}, {}
    for s in ds.load_dataset(tmp_path):
        k = s.params["pinion_specimen"]
        assert s.meta["gear_parameters"] == {"accuracy_grade": 7, "pinion_specimen": k, "gear_specimen": 0,
                                             "mounting": 0}
        te[k] = np.asarray(s["te_m"])
        table = excitation_table(pair, 7, k, 0, 0)
        rigid[k] = rigid_transmission_error_m(pair, table, np.asarray(s["theta_p_rad"]))
    d_te, d_rigid = te[1] - te[2], rigid[1] - rigid[2]
    assert np.ptp(d_te) > 10e-6                                   # other pinion, other TE (µm, not nm)
    assert np.corrcoef(d_te, d_rigid)[0, 1] > 0.85
    assert np.std(d_te - d_rigid) < 0.5 * np.std(d_te)


# --------------------------------------------------------------------------- by-specimen split


def _recs(specs_per_class, n=20_000):
    out = []
    for label, specs in enumerate(specs_per_class):
        for sp in specs:
            out.append(RecordingInfo(label=label, n_samples=n, scenario_id=f"c{label}-p{sp}",
                                     params={"pinion_specimen": sp}, label_name=f"class{label}"))
    return out


@pytest.mark.parametrize("specs", [[(0, 1, 2), (3, 4, 5)], [(0, 1), (2, 3)], [(0, 1, 2, 3), (7, 8)]])
def test_by_specimen_trains_and_tests_on_different_pinions(specs):
    recs = _recs(specs)
    for seed in range(3):
        idx = plan_windows(recs, 1000, 100, 200, split="by-specimen", seed=seed)
        for label in range(len(specs)):
            pins = {p: {recs[r].params["pinion_specimen"] for r in idx.recording[(idx.part == p) &
                    np.isin(idx.recording, [i for i, x in enumerate(recs) if x.label == label])]}
                    for p in range(3)}
            assert pins[2] and pins[0] and pins[1]
            assert not (pins[2] & (pins[0] | pins[1]))       # the test pinion is never seen in training
            if len(specs[label]) >= 3:
                assert not (pins[1] & pins[0])
        for p in range(3):                                       # and no sample is in two parts
            for q in range(p + 1, 3):
                assert not (idx.samples(p) & idx.samples(q))
        counts = np.bincount(idx.part, minlength=3)
        assert list(counts) == [2 * 100, 2 * 60, 2 * 40]         # 5:3:2 of 200 per class
    # the test pinion rotates with the seed
    tests = {seed: {recs[r].params["pinion_specimen"] for r in
                    plan_windows(recs, 1000, 100, 200, "by-specimen", seed).recording[
                        plan_windows(recs, 1000, 100, 200, "by-specimen", seed).part == 2]}
             for seed in range(2)}
    assert tests[0] != tests[1]


def test_by_specimen_refuses_a_class_with_one_pinion_and_names_it():
    with pytest.raises(ValueError, match="class 'class1' has 1 pinion_specimen"):
        plan_windows(_recs([(0, 1), (5,)]), 1000, 100, 100, split="by-specimen")
    no_key = [RecordingInfo(0, 20_000, "a", {"seed": 0}), RecordingInfo(1, 20_000, "b", {"seed": 0})]
    with pytest.raises(ValueError, match="needs the scenario parameter 'pinion_specimen'"):
        plan_windows(no_key, 1000, 100, 100, split="by-specimen")


def test_by_specimen_and_label_key_on_a_synthetic_dataset(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from classifier_fixtures import write_dataset
    from classifier.data import DataConfig, prepare

    root = write_dataset(tmp_path / "d", [{"fault": f, "pinion_specimen": p, "duration_s": 1.0}
                                          for f, ps in (("healthy", (0, 1, 2)), ("crack", (3, 4, 5)))
                                          for p in ps], specimen_effect=2.0)
    p = prepare(root, DataConfig(signal="te", window=500, step=100, windows_per_class=50, split="by-specimen"))
    test_ids = {p.recordings[r].scenario_id for r in p.index.recording[p.index.part == 2]}
    assert test_ids == {"rig-healthy-600rpm-0Nm-1s-seed0", "rig-crack-600rpm-0Nm-1s-seed0-p3"}
    # the specimen control: five healthy pinions labelled by their number
    ctl = write_dataset(tmp_path / "c", [{"fault": "healthy", "pinion_specimen": i, "duration_s": 1.0}
                                         for i in range(5)])
    q = prepare(ctl, DataConfig(signal="te", window=500, step=100, windows_per_class=50, split="blocked",
                                label_key="pinion_specimen"))
    assert q.classes == [f"pinion_specimen={i}" for i in range(5)]
    with pytest.raises(ValueError, match="label_key must be a scenario parameter"):
        prepare(ctl, DataConfig(signal="te", window=500, step=100, windows_per_class=50, label_key="pinion"))
