"""The classifier: Table 4 network, splits without leakage, data errors, training, save/load, CLI."""

import json

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from classifier.data import DataConfig, Normaliser, cut_windows, load_dataset, load_recordings, prepare
from classifier.model import Table4CNN, Table4Config, count_parameters
from classifier.persist import check_compatible, load_model
from classifier.pipeline import evaluate_saved, predict_saved, save_run, train_on_dataset
from classifier.splits import Holdout, RecordingInfo, plan_windows
from classifier.train import TrainConfig, fit, predict_logits
from classifier_fixtures import two_class_dataset, write_dataset

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def two_class(tmp_path_factory):
    """healthy vs crack, 3 s each, a clear difference (crack bump x5)."""
    return two_class_dataset(tmp_path_factory.mktemp("two"), duration_s=3.0, difference=5.0)


# --------------------------------------------------------------------------- the network
def test_parameter_count_is_the_one_table4_implies():
    net = Table4CNN(input_length=2000, n_classes=5)
    # conv1 1*4*3+4, conv2 4*8*3+8, dense 4000*32+32, output 32*5+5
    assert count_parameters(net) == 16 + 104 + 128_032 + 165 == 128_317
    assert Table4Config(input_length=2000).flatten_size == 4000


def test_layer_shapes_follow_table4():
    net = Table4CNN(input_length=2000, n_classes=5).eval()
    shapes = {}
    for name in ("conv1", "pool1", "conv2", "pool2", "flatten", "dense", "output"):
        getattr(net, name).register_forward_hook(lambda m, i, o, name=name: shapes.__setitem__(name, tuple(o.shape)))
    net(torch.zeros(3, 2000))
    assert shapes == {"conv1": (3, 4, 2000), "pool1": (3, 4, 1000), "conv2": (3, 8, 1000),
                      "pool2": (3, 8, 500), "flatten": (3, 4000), "dense": (3, 32), "output": (3, 5)}


@pytest.mark.parametrize("length", [1000, 1023, 10240])
def test_any_input_length(length):
    net = Table4CNN(input_length=length, n_classes=3).eval()
    assert net(torch.zeros(2, 1, length)).shape == (2, 3)


def test_bad_architecture_is_refused():
    with pytest.raises(ValueError, match="input_length"):
        Table4Config(input_length=3)
    with pytest.raises(ValueError, match="n_classes"):
        Table4Config(n_classes=1)


# --------------------------------------------------------------------------- splits
def _recs(n_per_class=2, length=60_000, seeds=(0,)):
    return [RecordingInfo(label=c, n_samples=length, scenario_id=f"c{c}-s{s}-{k}", params={"seed": s})
            for c in range(3) for s in seeds for k in range(n_per_class)]


def _disjoint(index):
    parts = [index.samples(p) for p in range(3)]
    return not (parts[0] & parts[1] or parts[0] & parts[2] or parts[1] & parts[2])


def test_blocked_split_never_shares_a_sample():
    index = plan_windows(_recs(), window=2000, step=100, windows_per_class=500, split="blocked")
    assert _disjoint(index)
    for p, n in zip(range(3), (250, 150, 100)):   # 5:3:2 per class
        assert np.sum(index.part == p) == 3 * n
    # every window lies inside its recording's block
    for r, s, p in zip(index.recording, index.start, index.part):
        lo, hi = [(0, 30_000), (30_000, 48_000), (48_000, 60_000)][p]
        assert lo <= s and s + 2000 <= hi


@settings(max_examples=40, deadline=None)
@given(length=st.integers(500, 6000), window=st.integers(10, 400), step=st.integers(1, 300),
       n_recs=st.integers(1, 3), split=st.sampled_from(["blocked", "by-scenario"]))
def test_no_split_but_paper_ever_shares_a_sample(length, window, step, n_recs, split):
    recs = [RecordingInfo(label=c, n_samples=length + 37 * k, scenario_id=f"{c}-{k}", params={"seed": k})
            for c in range(2) for k in range(3 * n_recs)]
    try:
        index = plan_windows(recs, window, step, None, split=split, holdout=Holdout("seed"))
    except ValueError as exc:   # a block too short for one window: refused, never silently leaky
        assert "hold" in str(exc) or "window must be" in str(exc)
        return
    assert _disjoint(index)
    assert all((index.start[k] + window <= recs[r].n_samples) for k, r in enumerate(index.recording))


def test_by_scenario_split_holds_out_whole_recordings():
    recs = _recs(n_per_class=1, length=30_000, seeds=(0, 1, 2, 3))
    index = plan_windows(recs, window=2000, step=100, windows_per_class=200, split="by-scenario",
                         holdout=Holdout("seed"))
    assert _disjoint(index)
    part_of = {}
    for r, p in zip(index.recording, index.part):
        assert part_of.setdefault(int(r), int(p)) == int(p)   # one part per recording
    assert {recs[r].params["seed"] for r, p in part_of.items() if p == 2} == {3}
    assert {recs[r].params["seed"] for r, p in part_of.items() if p == 1} == {2}
    explicit = plan_windows(recs, 2000, 100, 200, "by-scenario", holdout=Holdout("seed", (0,), (1,)))
    assert {recs[r].params["seed"] for r in explicit.recording[explicit.part == 2]} == {0}


def test_paper_split_does_overlap_for_overlapping_windows():
    """The paper's protocol: windows every 100 samples, shuffled: train and test share samples."""
    index = plan_windows(_recs(n_per_class=1), window=2000, step=100, windows_per_class=500,
                         split="paper", seed=0)
    train, test = index.samples(0), index.samples(2)
    assert len(train & test) > 0.9 * len(test)   # nearly every test sample was seen in training
    # with non-overlapping windows (step >= window) it does not
    index = plan_windows(_recs(n_per_class=1, length=200_000), 2000, 2000, 90, "paper", seed=0)
    assert _disjoint(index)


def test_split_errors_are_clear():
    with pytest.raises(ValueError, match="window must be at most the recording length"):
        plan_windows(_recs(length=1000), window=2000, step=100, windows_per_class=10)
    with pytest.raises(ValueError, match="hold .* windows"):
        plan_windows(_recs(length=10_000), window=2000, step=100, windows_per_class=500)
    with pytest.raises(ValueError, match="split must be one of"):
        plan_windows(_recs(), 2000, 100, 10, split="random")
    with pytest.raises(ValueError, match=">= 3 distinct values"):
        plan_windows(_recs(seeds=(0, 1)), 2000, 100, 10, split="by-scenario")


@pytest.mark.parametrize("split", ["blocked", "paper"])
def test_fit_windows_per_class_takes_the_largest_number_that_fits(split):
    """The README's recordings (2 s, 0.6 s of band-pass settling cut: 14,000 samples, four per class):
    the blocked test block (the last 2,800 samples) holds 9 windows of 2,000 every 100 per recording,
    36 per class, so the 5:3:2 deal tops out at 183 (92 / 55 / 36); the paper split takes every
    window of every recording, 4 x 121 = 484 (242 / 145 / 97)."""
    from classifier.splits import WindowsDoNotFit, fit_windows_per_class

    recs = _recs(n_per_class=4, length=14_000)
    n = fit_windows_per_class(recs, 2000, 100, 500, split)
    assert n == {"blocked": 183, "paper": 484}[split]
    index = plan_windows(recs, 2000, 100, n, split)
    assert (np.bincount(index.part[index.recording < 4]) == ([92, 55, 36] if split == "blocked" else [242, 145, 97])).all()
    if split == "blocked":
        assert _disjoint(index)
        for more in range(n + 1, 500, 7):
            with pytest.raises(WindowsDoNotFit, match=r"hold \d+ windows"):
                plan_windows(recs, 2000, 100, more, split)
    with pytest.raises(WindowsDoNotFit, match="hold 0 windows"):   # not even 10 fit: the planner's error
        fit_windows_per_class(_recs(length=2500), 2000, 100, 500, "blocked")
    with pytest.raises(ValueError, match=">= 3 distinct values"):  # not a matter of room: as before
        fit_windows_per_class(_recs(length=14_000), 2000, 100, 500, "by-scenario")


def test_train_takes_the_windows_the_recordings_hold_and_says_so(tmp_path, two_class, capsys):
    """No --per-class: up to 500, here fewer (3 s recordings, window 1000), with a notice; the model
    records the number used, so evaluate's test part is the training split's. --per-class 500 asks
    for exactly 500 and is refused in one line."""
    from classifier.cli import main

    model = tmp_path / "m"
    assert main(["train", "--data", str(two_class), "--signal", "te", "--window", "1000",
                 "--epochs", "1", "--out", str(model)]) == 0
    captured = capsys.readouterr()
    cfg = json.loads((model / "config.json").read_text())["data"]
    n = cfg["windows_per_class"]
    assert 10 <= n < 500 and cfg["fit_windows"] is False
    assert f"gear-classify train: {n} windows per class (up to 500)" in captured.err
    assert "gear-classify train: training 1 epochs on" in captured.err
    assert main(["evaluate", "--model", str(model), "--data", str(two_class), "--json", str(tmp_path / "e.json")]) == 0
    e = json.loads((tmp_path / "e.json").read_text())
    assert e["part"] == "test" and e["n"] == 2 * (n - round(0.5 * n) - round(0.3 * n))
    capsys.readouterr()
    assert main(["train", "--data", str(two_class), "--signal", "te", "--window", "1000", "--per-class",
                 "500", "--epochs", "1", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "but 250 were asked for" in err
    assert not (tmp_path / "x").exists()


# --------------------------------------------------------------------------- data
def test_signals_and_normalisation_from_training_split_only(two_class):
    ds = load_dataset(two_class)
    assert ds.classes == ["crack", "healthy"]        # the paper's label order
    cfg = DataConfig(signal="te", window=1000, step=100, windows_per_class=100, split="blocked")
    p = prepare(ds, cfg)
    recs = load_recordings(ds, "te")
    X, _ = cut_windows(recs, p.index, p.classes)
    train = X[p.index.part == 0].astype(np.float64)
    assert p.normaliser.mean == pytest.approx(train.mean())
    assert p.normaliser.std == pytest.approx(train.std())
    assert abs(p.X["train"].mean()) < 1e-4 and p.X["test"].dtype == np.float32
    for signal in ("te-bandpass", "te-timed", "te-timed-bandpass", "te-model", "dte", "vib-disp", "vib-acc",
                   "te-angle", "vib-acc-angle"):
        rec = load_recordings(ds, signal)[0]
        assert rec.x.ndim == 1 and rec.x.size > 20_000 and np.isfinite(rec.x).all(), signal
    assert load_recordings(ds, "vib-acc")[0].rate == 10_240.0
    assert load_recordings(ds, "te-angle")[0].rate == 1000.0


def test_noise_is_seeded_and_at_the_requested_snr(two_class):
    ds = load_dataset(two_class)
    cfg = DataConfig(signal="te-model", window=1000, step=100, windows_per_class=40, snr_db=10.0)
    a, b = prepare(ds, cfg), prepare(ds, cfg)
    np.testing.assert_array_equal(a.X["train"], b.X["train"])
    c = prepare(ds, DataConfig(**{**cfg.__dict__, "seed": 1}))
    assert not np.array_equal(a.X["train"], c.X["train"])
    clean = load_recordings(ds, "te-model")[0].x
    from classifier.data import add_noise_to
    noisy = add_noise_to(load_recordings(ds, "te-model"), 10.0, seed=0)[0].x
    snr = 10 * np.log10(np.var(clean) / np.mean((noisy - clean) ** 2))
    assert snr == pytest.approx(10.0, abs=0.2)


def test_bad_data_gives_clear_errors(tmp_path, two_class):
    missing = write_dataset(tmp_path / "missing", [{"fault": "healthy"}, {"fault": "crack"}],
                            drop_channels=("te_count_rad",))
    with pytest.raises(ValueError, match="needs channel 'te_count_rad'"):
        prepare(missing, DataConfig(signal="te", window=1000, windows_per_class=10))
    with pytest.raises(ValueError, match="class 'broken' has no scenario"):
        prepare(two_class, DataConfig(window=1000, windows_per_class=10, classes=("healthy", "broken")))
    with pytest.raises(ValueError, match="window must be at most the recording length"):
        prepare(two_class, DataConfig(window=40_000, windows_per_class=10))
    with pytest.raises(ValueError, match="signal must be one of"):
        prepare(two_class, DataConfig(signal="temperature", window=1000, windows_per_class=10))
    with pytest.raises(ValueError, match="need >= 2 classes"):
        prepare(two_class, DataConfig(window=1000, windows_per_class=10, classes=("healthy",)))
    with pytest.raises(ValueError, match="manifest.json"):
        load_dataset(tmp_path)
    v2 = write_dataset(tmp_path / "v2", [{"fault": "healthy"}], schema_version=2)
    with pytest.raises(ValueError, match="schema_version must be 1"):
        load_dataset(v2)


# --------------------------------------------------------------------------- training
def test_tiny_two_class_dataset_trains_above_95_percent(two_class):
    cfg = DataConfig(signal="te", window=1000, step=100, windows_per_class=200, split="blocked")
    # lr 1e-3: at the paper's 1e-4, 12 epochs of 25 steps move the weights too little and the result
    # depends on the initialisation (seed 0 stays at chance; docs/results/README.md, Table 5 convergence)
    run = train_on_dataset(two_class, cfg, TrainConfig(epochs=12, seed=0, threads=1, lr=1e-3))
    assert run.summary["accuracy_mean"] > 95.0
    assert run.first.history.seconds < 15
    rep = run.first.report
    assert set(rep["per_class"]) == {"crack", "healthy"} and np.sum(rep["confusion"]) == rep["n"] == 80


def test_training_is_repeatable_and_repeats_give_mean_and_std():
    rng = np.random.default_rng(0)
    X = rng.standard_normal((64, 200)).astype(np.float32)
    y = (X[:, :10].mean(axis=1) > 0).astype(np.int64)
    m1, h1 = fit(X, y, X[:16], y[:16], 2, TrainConfig(epochs=3, seed=7))
    m2, h2 = fit(X, y, X[:16], y[:16], 2, TrainConfig(epochs=3, seed=7))
    assert h1.val_loss == h2.val_loss and h1.train_loss == h2.train_loss
    for a, b in zip(m1.state_dict().values(), m2.state_dict().values()):
        assert torch.equal(a, b)
    _, h3 = fit(X, y, X[:16], y[:16], 2, TrainConfig(epochs=3, seed=8))
    assert h3.train_loss != h1.train_loss


def test_repeats_summary(two_class):
    cfg = DataConfig(signal="te", window=1000, windows_per_class=60, split="paper")
    rr = train_on_dataset(two_class, cfg, TrainConfig(epochs=2), repeats=2)
    s = rr.summary
    assert s["repeats"] == 2 and len(s["accuracies"]) == 2
    assert s["accuracy_mean"] == pytest.approx(np.mean(s["accuracies"]))
    assert s["accuracy_std"] == pytest.approx(np.std(s["accuracies"], ddof=1))


# --------------------------------------------------------------------------- saved models
def test_saved_model_predicts_identically_and_rejects_mismatches(tmp_path, two_class):
    cfg = DataConfig(signal="te", window=1000, windows_per_class=60, split="blocked")
    tcfg = TrainConfig(epochs=3, seed=0)
    run = train_on_dataset(two_class, cfg, tcfg).first
    out = save_run(tmp_path / "model", run, tcfg, dataset_path=str(two_class))
    saved = load_model(out)
    X = run.prepared.X["test"]
    assert torch.equal(predict_logits(run.model, X), predict_logits(saved.model, X))
    conf = json.loads((out / "config.json").read_text())
    assert conf["architecture"]["input_length"] == 1000 and conf["label_map"] == {"crack": 0, "healthy": 1}
    assert conf["data"]["signal"] == "te" and conf["normalisation"]["std"] > 0
    assert conf["dataset"]["sha256"] == load_dataset(two_class).checksum() and conf["project_version"]
    # evaluating on the training dataset uses its test part, and gives the run's own numbers
    rep = evaluate_saved(out, two_class)
    assert rep["part"] == "test" and rep["accuracy"] == pytest.approx(run.report["accuracy"])
    rows = predict_saved(out, two_class)
    assert len(rows) == 2 * 291 and {"scenario", "start", "true", "predicted", "p_crack"} <= set(rows[0])
    # mismatches
    with pytest.raises(ValueError, match="window length must be 1000"):
        check_compatible(saved, window=2000)
    other = write_dataset(tmp_path / "other", [{"fault": f, "duration_s": 1.0} for f in ("healthy", "pitting")])
    with pytest.raises(ValueError, match="label set mismatch.*'pitting'"):
        evaluate_saved(out, other)
    # the weights file is a plain state_dict (weights_only loading)
    state = torch.load(out / "weights.pt", weights_only=True)
    assert set(state) >= {"conv1.weight", "conv2.weight", "dense.weight", "output.weight"}


def test_normaliser_round_trip():
    n = Normaliser.fit(np.arange(10, dtype=np.float32).reshape(2, 5))
    assert Normaliser.from_dict(n.to_dict()) == n


# --------------------------------------------------------------------------- CLI
def test_cli_train_evaluate_predict(tmp_path, two_class, capsys):
    from classifier.cli import main

    model = tmp_path / "m"
    assert main(["train", "--data", str(two_class), "--signal", "te", "--window", "1000",
                 "--per-class", "60", "--epochs", "2", "--out", str(model)]) == 0
    assert "accuracy" in capsys.readouterr().out
    assert main(["evaluate", "--model", str(model), "--data", str(two_class), "--json",
                 str(tmp_path / "m.json")]) == 0
    assert json.loads((tmp_path / "m.json").read_text())["part"] == "test"
    assert capsys.readouterr().out.splitlines()[0] == "evaluated on the test windows"
    assert main(["evaluate", "--model", str(model), "--data", str(two_class), "--part", "all"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "evaluated on all windows"   # was "on the all windows"
    assert main(["predict", "--model", str(model), "--data", str(two_class), "--out",
                 str(tmp_path / "p.csv")]) == 0
    header = (tmp_path / "p.csv").read_text().splitlines()[0]
    assert header == "scenario,start,true,predicted,p_crack,p_healthy"
    # bad input: one line on stderr, exit status 2
    assert main(["train", "--data", str(two_class), "--window", "90000", "--per-class", "10",
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "error: --window must be at most the recording length" in err and "Traceback" not in err


def test_the_classifier_never_imports_fmu_code():
    import subprocess
    import sys

    code = ("import sys, classifier.cli, classifier.experiments, classifier.demo, classifier.pipeline, "
            "classifier.report; classifier.cli.build_parser(); "
            "bad = [m for m in ('fmpy', 'pythonfmu', 'gearte_fmi', 'cosim.rig', 'cosim.master', 'cosim.batch', "
            "'build_fmu', 'gearte_build') if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_by_scenario_split_on_a_dataset(tmp_path):
    data = two_class_dataset(tmp_path / "seeds", duration_s=1.0, seeds=(0, 1, 2), difference=5.0)
    cfg = DataConfig(signal="te", window=1000, windows_per_class=30, split="by-scenario",
                     holdout=Holdout("seed"))
    p = prepare(data, cfg)
    seed_of = [r.params["seed"] for r in p.recordings]
    parts = {int(part): {seed_of[r] for r in p.index.recording[p.index.part == part]} for part in range(3)}
    assert parts == {0: {0}, 1: {1}, 2: {2}}
    assert p.y["test"].tolist().count(0) == p.y["test"].tolist().count(1) == 6


def test_diagnostics_count_dead_units_and_plateau():
    import torch

    from classifier.diagnostics import dead_units, epochs_at_chance, per_window_standardise
    from classifier.model import Table4CNN, Table4Config

    torch.manual_seed(0)
    m = Table4CNN(Table4Config(input_length=200, n_classes=3))
    with torch.no_grad():
        m.dense.bias[:5] = -1e6          # five dense units can never fire
    d = dead_units(m, np.random.default_rng(0).standard_normal((20, 200)).astype(np.float32))
    assert d["dense_dead"] >= 5 and d["dense_units"] == 32 and d["conv1_units"] == 4
    assert epochs_at_chance([33.0, 34.0, 39.0, 90.0], 3) == 2
    assert epochs_at_chance([33.0, 34.0], 3) == 2
    X = np.array([[1.0, 2.0, 3.0], [10.0, 10.0, 10.0]])
    Y = per_window_standardise(X)
    assert np.allclose(Y[0].mean(), 0) and np.allclose(Y[0].std(), 1) and np.all(Y[1] == 0)


# --------------------------------------------------------------------------- report figures
def _titles(fig):
    texts = [fig._suptitle] if fig._suptitle is not None else []
    texts += [t for ax in fig.axes for t in (ax.title, ax._left_title, ax._right_title) if t.get_text()]
    return texts


def _assert_titles_inside(fig):
    """Every title's rendered bounding box (Agg renderer, after the layout) lies inside the figure."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    texts = _titles(fig)
    assert texts
    for t in texts:
        b = t.get_window_extent(renderer)
        assert box.x0 <= b.x0 and b.x1 <= box.x1 and box.y0 <= b.y0 and b.y1 <= box.y1, \
            (t.get_text(), b.bounds, box.bounds)


def _report_doc():
    classes = ["crack", "healthy", "pitting", "broken", "double-crack"]
    hist = {"val_acc": [20.0, 40.0, 60.0], "train_acc": [25.0, 45.0, 65.0]}
    results = [{"condition": c, "role": role, "signal": signal, "split": "blocked", "history": hist,
                "classes": classes, "confusion_sum": (np.eye(5, dtype=int) * 20).tolist(), "accuracy_mean": 100.0}
               for c in ("0 N·m", "10 N·m") for role, signal in (("te", "te-timed-bandpass"), ("vibration", "vib-acc"))]
    return {"title": "Table 6: rig, five classes, 600 rpm, 0 and 10 N·m", "experiment": "table6-by-specimen",
            "results": results}


@pytest.mark.parametrize("figure", ["confusion", "curves"])
def test_report_figure_titles_lie_inside_the_figure(figure):
    """The confusion figure's title (its class legend) is wider than the figure on one line: it wraps."""
    from classifier.report import confusion_figure, curves_figure

    fig = (confusion_figure if figure == "confusion" else curves_figure)(_report_doc(), "blocked")
    try:
        _assert_titles_inside(fig)
        if figure == "confusion":
            assert "\n" in fig._suptitle._get_wrapped_text()    # it did not fit on one line
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def test_figure26_titles_lie_inside_the_figure():
    """The demo's Figure-26 plot: the long band-passed TE axis title wraps inside the figure."""
    from cosim.plots import te_vibration_figure

    t = np.arange(2000) / 1e4
    run = {"time_s": t, "te": np.sin(500 * t), "accel_time_s": t, "accel": np.cos(500 * t)}
    fig = te_vibration_figure({c: run for c in ("healthy", "crack", "pitting", "broken", "double-crack")},
                              te_label="time-interval encoder TE, band-passed 10-1000 Hz (µrad)",
                              title="Figure 26 style: measured TE after the band-pass (rig, 600 rpm, 10 N·m)")
    try:
        _assert_titles_inside(fig)
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def test_train_by_specimen_tests_on_the_requested_number_of_pinions(tmp_path, capsys):
    """`--test-pinions 2` on three pinions per class: the saved model keeps 2, its test part holds
    two pinions of each class and the third trains (no pinion in two parts); a class with fewer
    than N + 1 pinions, N < 1 and another split are refused in one line, nothing written."""
    from classifier.cli import main

    data = write_dataset(tmp_path / "d", [{"fault": f, "pinion_specimen": p, "duration_s": 1.0}
                                          for f, ps in (("healthy", (1, 2, 3)), ("crack", (4, 5, 6)))
                                          for p in ps], difference=5.0)
    model = tmp_path / "m"
    assert main(["train", "--data", str(data), "--signal", "te", "--window", "1000", "--split", "by-specimen",
                 "--test-pinions", "2", "--epochs", "1", "--out", str(model)]) == 0
    capsys.readouterr()
    saved = load_model(model)
    assert saved.data_config.test_pinions == 2
    p = prepare(data, saved.data_config)
    pins = {part: {p.recordings[r].params["pinion_specimen"] for r in p.index.recording[p.index.part == part]}
            for part in range(3)}
    assert pins == {2: {1, 2, 4, 5}, 0: {3, 6}, 1: {3, 6}}        # two pinions rotated in; the third cut in time
    assert DataConfig.from_dict({k: v for k, v in DataConfig().to_dict().items()
                                 if k != "test_pinions"}).test_pinions == 1   # models saved before the field
    for argv, what in ((["--split", "by-specimen", "--test-pinions", "3"], "class 'crack' has 3 pinion_specimen"),
                       (["--test-pinions", "2"], "--test-pinions goes with --split by-specimen")):
        out = tmp_path / "x"
        assert main(["train", "--data", str(data), "--signal", "te", "--window", "1000", *argv,
                     "--epochs", "1", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and what in err[0] and not out.exists(), err
    with pytest.raises(SystemExit) as exc:      # argparse: its usage, then the one error line
        main(["train", "--data", str(data), "--split", "by-specimen", "--test-pinions", "0", "--out", str(out)])
    assert exc.value.code == 2 and "--test-pinions must be >= 1, got 0" in capsys.readouterr().err
