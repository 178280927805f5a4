"""Import of measured rig recordings (`cosim.measured`, `gear-cosim import`).

Every input file here is written by the test itself with plain Python / numpy (literal CSV text,
`np.savez`), never by gearte, so the import is tested against its documented format: column names
with units, rates from the spec or a time column, edge time-stamps or counts.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim import dataset as ds
from cosim.measured import MeasuredDataError, import_recordings, timed_counts_from_edges

Z1, Z2, CPR = 50, 150, 40_000
F_IN_HZ = 10.0                          # 600 rpm
TE_AMP_RAD = 2e-5                       # output-shaft TE amplitude of the constructed recordings
MESH_HZ = Z1 * F_IN_HZ                  # 500 Hz


def _spec(folder: Path, body: str, rig: str | None = None) -> Path:
    rig = rig if rig is not None else (f"z1 = {Z1}\nz2 = {Z2}\nencoder_counts_per_rev = {CPR}\nfs_hz = 10000\n"
                                       "accel_fs_hz = 10240\nspeed_rpm = 600\nload_Nm = 10\n")
    p = folder / "spec.toml"
    p.write_text("[rig]\n" + rig + "\n" + body, encoding="utf-8")
    return p


def _te_true(t):
    return TE_AMP_RAD * np.sin(2 * np.pi * MESH_HZ * t)


def _edges(duration_s: float, offset_s: float = 0.0):
    """Edge times of both encoders: input at constant speed, output lagging by `_te_true`.

    Output edge k is where theta_in(t) z1/z2 - TE(t) = k 2 pi / CPR: solved by fixed-point iteration
    (the TE term is a contraction: |dTE/dt| << output speed)."""
    w_in = 2 * np.pi * F_IN_HZ
    k_in = np.arange(int(duration_s * F_IN_HZ * CPR) + 1)
    t_in = k_in * (2 * np.pi / CPR) / w_in + offset_s
    w_out = w_in * Z1 / Z2
    k_out = np.arange(int(duration_s * F_IN_HZ * CPR * Z1 / Z2) + 1)
    t_out = k_out * (2 * np.pi / CPR) / w_out
    for _ in range(30):
        t_out = (k_out * (2 * np.pi / CPR) + _te_true(t_out - offset_s)) / w_out
    return t_in, t_out + offset_s


def _csv(path: Path, header: list[str], columns: list[np.ndarray], fmt: str = "{:.12g}") -> Path:
    n = max(len(c) for c in columns)
    lines = ["# written by the test, by hand", ",".join(header)]
    for i in range(n):
        lines.append(",".join(fmt.format(c[i]) if i < len(c) else "" for c in columns))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# --------------------------------------------------------------------------------------------------
# the good path


def test_counts_csv_by_hand_give_the_count_te_of_the_formula(tmp_path):
    # eight samples of two encoders, written by hand: TE = counts_in z1/z2 - counts_out, in rad
    (tmp_path / "enc.csv").write_text(
        "# rig 3, pinion 7, run a\n"
        "time_s,encoder_in_counts,encoder_out_counts\n"
        "0.0000,0,0\n0.0001,40,13\n0.0002,80,26\n0.0003,120,40\n"
        "0.0004,160,53\n0.0005,200,66\n0.0006,240,80\n0.0007,280,93\n"
        "0.0008,320,106\n0.0009,360,120\n0.0010,400,133\n0.0011,440,146\n"
        "0.0012,480,160\n0.0013,520,173\n0.0014,560,186\n0.0015,600,200\n", encoding="utf-8")
    spec = _spec(tmp_path, 'id = "p7-a"\nlabel = "healthy"\npinion_specimen = 7\nmounting = 3\n'
                           'encoders = "enc.csv"\n', rig=f"z1 = 50\nz2 = 150\nencoder_counts_per_rev = 40000\n"
                                                         "speed_rpm = 600\nload_Nm = 10\n")
    spec.write_text(spec.read_text().replace("id =", "[[recording]]\nid ="))
    m = import_recordings(spec, tmp_path / "DS")
    (entry,) = m["scenarios"]
    assert entry["params"]["fault_class"] == "healthy" and entry["params"]["pinion_specimen"] == 7
    assert entry["params"]["mounting"] == 3 and entry["recording_id"] == "p7-a"
    sc = ds.read_entry(tmp_path / "DS", entry)             # sha256 verified
    assert sc.meta["fs_hz"] == pytest.approx(10_000.0, rel=1e-9)
    ci = np.array([0, 40, 80, 120, 160, 200, 240, 280, 320, 360, 400, 440, 480, 520, 560, 600])
    co = np.array([0, 13, 26, 40, 53, 66, 80, 93, 106, 120, 133, 146, 160, 173, 186, 200])
    expected = (ci * 50 - co * 150) * 2 * np.pi / (40_000 * 150)
    np.testing.assert_allclose(sc["te_count_rad"], expected, rtol=0, atol=1e-15)
    assert sc.meta["source_files"]["encoders"]["sha256"] == ds.sha256_file(tmp_path / "enc.csv")
    assert ds.verify_dataset(tmp_path / "DS") == []


def test_edge_timestamps_give_the_timed_te_to_a_fraction_of_a_count(tmp_path):
    t_in, t_out = _edges(0.4)
    _csv(tmp_path / "edges.csv", ["encoder_in_edge_s", "encoder_out_edge_s"], [t_in, t_out], fmt="{:.15e}")
    spec = _spec(tmp_path, '[[recording]]\nlabel = "broken"\nencoders = "edges.csv"\n')
    m = import_recordings(spec, tmp_path / "DS")
    sc = ds.read_entry(tmp_path / "DS", m["scenarios"][0])
    # the record's time zero (on the edges' clock) is the first instant with two edges of each encoder
    assert sc.meta["record_start_s"] == max(t_in[1], t_out[1])
    te, truth = sc["te_timed_rad"], _te_true(sc["time_s"] + sc.meta["record_start_s"])
    # one count is 157 µrad; the time-interval method resolves the 20 µrad ripple to ~1 % of it (the
    # linear interpolation over one edge period, 2.5 µs, of a 500 Hz sine: (w dt)^2/8 relative)
    err = te - truth - np.mean(te - truth)
    assert np.max(np.abs(err)) < 0.02 * TE_AMP_RAD
    # the count channel cannot see it: its error is of the order of one count
    count = 2 * np.pi / CPR
    assert np.std(sc["te_count_rad"] - truth) > 0.1 * count * Z1 / Z2
    assert sc["encoder_out_counts"][0] == 1     # the slower shaft's edges 0 and 1 are all it had by time zero
    assert sc["encoder_in_counts"][0] == 3      # the input turns 3x faster: 4 edges by then


def test_timed_counts_are_exact_for_a_constant_speed():
    edges = np.arange(100) * 1e-3
    t = np.array([0.0015, 0.0502, 0.09])
    np.testing.assert_allclose(timed_counts_from_edges(edges, t), [1.5, 50.2, 90.0], rtol=0, atol=1e-9)


def test_npz_and_csv_of_the_same_data_give_the_same_channels(tmp_path):
    t = np.arange(4000) / 10_000.0
    ci = np.floor(CPR * F_IN_HZ * t).astype(np.int64)
    co = np.floor(CPR * F_IN_HZ * t * Z1 / Z2 - 3.3 * np.sin(2 * np.pi * 20 * t)).astype(np.int64)
    acc_t = np.arange(4096) / 10_240.0
    acc_g = 0.5 * np.sin(2 * np.pi * MESH_HZ * acc_t)
    np.savez(tmp_path / "enc.npz", encoder_in_counts=ci, encoder_out_counts=co)
    np.savez(tmp_path / "acc.npz", accel_g=acc_g)
    _csv(tmp_path / "enc.csv", ["encoder_in_counts", "encoder_out_counts"], [ci, co], fmt="{:d}")
    _csv(tmp_path / "acc.csv", ["accel_time_s", "accel_g"], [acc_t, acc_g], fmt="{:.17g}")
    a = _spec(tmp_path, '[[recording]]\nlabel = "crack"\nencoders = "enc.npz"\naccelerometer = "acc.npz"\n')
    ma = import_recordings(a, tmp_path / "A")
    b = _spec(tmp_path, '[[recording]]\nlabel = "crack"\nencoders = "enc.csv"\naccelerometer = "acc.csv"\n')
    mb = import_recordings(b, tmp_path / "B")
    sa, sb = ds.read_entry(tmp_path / "A", ma["scenarios"][0]), ds.read_entry(tmp_path / "B", mb["scenarios"][0])
    for ch in ("te_count_rad", "encoder_in_counts", "accel_m_per_s2", "accel_time_s"):
        # bit-equal: the same files through the same import code
        np.testing.assert_array_equal(sa[ch], sb[ch])
    # g to m/s² by standard gravity; no sensor voltage without a sensitivity (none is made up)
    np.testing.assert_allclose(sa["accel_m_per_s2"], acc_g[: sa["accel_m_per_s2"].size] * 9.80665, rtol=1e-15)
    assert "accel_V" not in sa.arrays and sa.meta["accelerometer"]["sensitivity_V_per_m_per_s2"] is None
    # the accelerometer is kept over the encoder record's duration (n samples at fs: n / fs seconds)
    assert sa.meta["accel_fs_hz"] == 10_240.0 and sa["accel_time_s"][-1] < sa["time_s"].size / 10_000.0
    assert sa["accel_time_s"].size == 4096


def test_repeats_and_baselines_are_recorded_and_the_classifier_reads_them(tmp_path):
    t = np.arange(6000) / 10_000.0
    ci = np.floor(CPR * F_IN_HZ * t).astype(np.int64)
    for name, bump in (("h0", 0.0), ("h1", 0.0), ("b0", 4.0)):
        co = np.floor(CPR * F_IN_HZ * t * Z1 / Z2 - bump * (np.mod(F_IN_HZ * t, 1.0) < 0.02)).astype(np.int64)
        np.savez(tmp_path / f"{name}.npz", encoder_in_counts=ci, encoder_out_counts=co)
    spec = _spec(tmp_path, "".join(
        f'[[recording]]\nid = "{rid}"\nlabel = "{lab}"\nseed = {seed}\npinion_specimen = 4\nencoders = "{rid}.npz"\n'
        + (f'baseline_of = "h0"\n' if rid == "b0" else "")
        for rid, lab, seed in (("h0", "healthy", 0), ("h1", "healthy", 1), ("b0", "broken", 0))))
    m = import_recordings(spec, tmp_path / "DS")
    ids = {e["recording_id"]: e["id"] for e in m["scenarios"]}
    broken = next(e for e in m["scenarios"] if e["recording_id"] == "b0")
    assert broken["baseline_id"] == ids["h0"] == broken["params"]["baseline_of"]   # as a batch writes it
    from classifier import data as cdata

    d = cdata.load_dataset(tmp_path / "DS")
    assert sorted(s.label for s in d.scenarios) == ["broken", "healthy", "healthy"]
    recs = cdata.load_recordings(d, "te")
    assert all(r.x.size == 6000 and r.rate == 10_000.0 for r in recs)


# --------------------------------------------------------------------------------------------------
# bad files: one line naming the file and the column, row or key; nothing written


def _good_counts(folder: Path) -> None:
    (folder / "enc.csv").write_text("encoder_in_counts,encoder_out_counts\n" +
                                    "".join(f"{4 * i},{i + i // 3}\n" for i in range(40)), encoding="utf-8")


BAD_CASES = {
    "not a number": (lambda d: (d / "enc.csv").write_text(
        "encoder_in_counts,encoder_out_counts\n" + "".join(f"{i},{i}\n" for i in range(20)) + "21,x1\n"),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n', ["'encoder_out_counts'", "row 21", "'x1'"]),
    "missing column": (lambda d: (d / "enc.csv").write_text(
        "encoder_in_counts\n" + "".join(f"{i}\n" for i in range(20))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n', ["'encoder_out_counts'", "missing"]),
    "fractional count": (lambda d: (d / "enc.csv").write_text(
        "encoder_in_counts,encoder_out_counts\n" + "".join(f"{i},{i / 2}\n" for i in range(20))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n', ["'encoder_out_counts'", "row 2", "whole"]),
    "nan": (lambda d: (d / "enc.csv").write_text(
        "encoder_in_counts,encoder_out_counts\n" + "".join(f"{i},{'nan' if i == 5 else i}\n" for i in range(20))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n', ["'encoder_out_counts'", "row 6", "finite"]),
    "unknown column": (lambda d: (d / "enc.csv").write_text(
        "encoder_in_counts,encoder_out_counts,te\n" + "".join(f"{i},{i},0\n" for i in range(20))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n', ["'te'", "not one of"]),
    "uneven time": (lambda d: (d / "enc.csv").write_text(
        "time_s,encoder_in_counts,encoder_out_counts\n" +
        "".join(f"{i * 1e-4 + (5e-5 if i == 9 else 0):.6f},{i},{i}\n" for i in range(20))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n', ["'time_s'", "row 10", "uniformly"]),
    "rate disagrees": (lambda d: (d / "enc.csv").write_text(
        "time_s,encoder_in_counts,encoder_out_counts\n" + "".join(f"{i * 2e-4:.6f},{i},{i}\n" for i in range(20))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n', ["'time_s'", "5000", "fs_hz = 10000"]),
    "edges go back": (lambda d: (d / "e.csv").write_text(
        "encoder_in_edge_s,encoder_out_edge_s\n" + "".join(f"{i * 1e-5 if i != 7 else 5e-5:.6e},{i * 3e-5:.6e}\n"
                                                           for i in range(400))),
        '[[recording]]\nlabel = "healthy"\nencoders = "e.csv"\n', ["'encoder_in_edge_s'", "row 8", "increase"]),
    "bad label": (_good_counts, '[[recording]]\nlabel = "worn"\nencoders = "enc.csv"\n', ["label", "'worn'", "healthy"]),
    "unknown key": (_good_counts, '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\nrpm = 600\n',
                    ["'rpm'", "not one of"]),
    "negative load": (_good_counts, '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\nload_Nm = -1\n',
                      ["load_Nm", "[0, 100000]", "-1"]),
    "missing file": (lambda d: None, '[[recording]]\nlabel = "healthy"\nencoders = "nope.csv"\n',
                     ["nope.csv", "no such file"]),
    "volts without sensitivity": (lambda d: (_good_counts(d), (d / "a.csv").write_text(
        "accel_V\n" + "".join(f"{0.01 * i}\n" for i in range(40)))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\naccelerometer = "a.csv"\n',
        ["'accel_V'", "accel_sensitivity_V_per_m_per_s2"]),
    "ragged row": (lambda d: (d / "enc.csv").write_text(
        "encoder_in_counts,encoder_out_counts\n" + "".join(f"{i},{i}\n" for i in range(20)) + "1,2,3\n"),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n', ["row 21", "3 cells"]),
    "single table": (_good_counts, '[recording]\nlabel = "healthy"\nencoders = "enc.csv"\n',
                     ["[[recording]]", "single table"]),
    "not a zip": (lambda d: (d / "enc.npz").write_bytes(b"encoder_in_counts,1,2"),
                  '[[recording]]\nlabel = "healthy"\nencoders = "enc.npz"\n', ["enc.npz", "not an .npz"]),
    "baseline names nothing": (_good_counts,
                               '[[recording]]\nid = "a"\nlabel = "broken"\nencoders = "enc.csv"\nbaseline_of = "zz"\n',
                               ["baseline_of", "'zz'"]),
    "duplicate id": (_good_counts, '[[recording]]\nid = "a"\nlabel = "healthy"\nencoders = "enc.csv"\n'
                                   '[[recording]]\nid = "a"\nlabel = "broken"\nencoders = "enc.csv"\n',
                     ["recording 2", "'a'", "recording 1", "unique"]),
    "baseline is itself": (_good_counts, '[[recording]]\nid = "a"\nlabel = "broken"\nencoders = "enc.csv"\n'
                                         'baseline_of = "a"\n', ["baseline_of", "'a'", "itself"]),
    "baseline not healthy": (_good_counts, '[[recording]]\nid = "a"\nlabel = "crack"\nencoders = "enc.csv"\n'
                                           '[[recording]]\nid = "b"\nlabel = "broken"\nencoders = "enc.csv"\n'
                                           'baseline_of = "a"\n', ["recording 2", "'a'", "'crack'", "'healthy'"]),
    "baselines in a cycle": (_good_counts, '[[recording]]\nid = "a"\nlabel = "healthy"\nencoders = "enc.csv"\n'
                                           'baseline_of = "b"\n[[recording]]\nid = "b"\nlabel = "broken"\n'
                                           'encoders = "enc.csv"\nbaseline_of = "a"\n',
                             ["recording 1", "'b'", "'broken'", "'healthy'"]),
    "baseline of another mounting": (_good_counts, '[[recording]]\nid = "a"\nlabel = "healthy"\nmounting = 1\n'
                                                   'encoders = "enc.csv"\n[[recording]]\nid = "b"\nlabel = "broken"\n'
                                                   'mounting = 2\nencoders = "enc.csv"\nbaseline_of = "a"\n',
                                     ["recording 2", "mounting = 2", "mounting = 1"]),
    "semicolons": (lambda d: (d / "enc.csv").write_text(
        "encoder_in_counts;encoder_out_counts\n" + "".join(f"{i};{i}\n" for i in range(20))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n', ["enc.csv", "commas", "';'"]),
    "trailing comma": (lambda d: (d / "enc.csv").write_text(
        "encoder_in_counts,encoder_out_counts,\n" + "".join(f"{i},{i},\n" for i in range(20))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n', ["enc.csv", "column 3", "no name"]),
    "complex npz": (lambda d: np.savez(d / "enc.npz", encoder_in_counts=np.arange(20) + 1j,
                                       encoder_out_counts=np.arange(20)),
                    '[[recording]]\nlabel = "healthy"\nencoders = "enc.npz"\n',
                    ["'encoder_in_counts'", "real numbers", "complex128"]),
    "counter wrapped": (lambda d: (d / "enc.csv").write_text(
        "encoder_in_counts,encoder_out_counts\n" + "".join(f"{(4000 * i) % 65536},{i}\n" for i in range(20))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n',
        ["'encoder_in_counts'", "-61536", "row 17 to row 18", "wrapped"]),
    "accelerometer overflows": (lambda d: (_good_counts(d), (d / "a.csv").write_text(
        "accel_g\n" + "".join(f"{1e308 if i == 4 else 0.1}\n" for i in range(40)))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\naccelerometer = "a.csv"\n',
        ["a.csv", "'accel_g'", "row 5", "1e+308"]),
    "edges span too long": (lambda d: np.savez(d / "e.npz", encoder_in_edge_s=np.array([0.0, 1.0, 2.0, 1e5]),
                                               encoder_out_edge_s=np.array([0.0, 1.0, 2.0, 1e5])),
                            '[[recording]]\nlabel = "healthy"\nencoders = "e.npz"\nfs_hz = 1e7\n',
                            ["e.npz", "99999 s", "fs_hz = 1e+07", "134217728"]),
    "accelerometer starts later": (lambda d: (_good_counts(d), (d / "a.csv").write_text(
        "accel_time_s,accel_g\n" + "".join(f"{0.5 + i / 10240},0.1\n" for i in range(60)))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\naccelerometer = "a.csv"\n',
        ["a.csv", "starts 0.5 s after"]),
    "two accelerometer starts": (lambda d: (_good_counts(d), (d / "a.csv").write_text(
        "accel_time_s,accel_g\n" + "".join(f"{i / 10240},0.1\n" for i in range(60)))),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\naccelerometer = "a.csv"\naccel_start_s = -0.01\n',
        ["a.csv", "'accel_time_s' starts at 0 s", "accel_start_s = -0.01"]),
    "fraction printed as a number": (lambda d: (d / "enc.csv").write_text(
        "encoder_in_counts,encoder_out_counts\n" + "".join(f"{i},{i}\n" for i in range(20)) + "20,20.5\n"),
        '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n', ["row 21 is 20.5 ("]),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_a_bad_file_is_refused_in_one_line_and_nothing_is_written(tmp_path, case):
    write, body, words = BAD_CASES[case]
    write(tmp_path)
    spec = _spec(tmp_path, body)
    before = sorted(os.listdir(tmp_path))
    with pytest.raises(MeasuredDataError) as exc:
        import_recordings(spec, tmp_path / "DS")
    msg = str(exc.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)
    assert sorted(os.listdir(tmp_path)) == before           # no DS, no temporary folder


def test_numpys_csv_reader_gives_the_cell_by_cell_readers_numbers_and_defers_to_it_on_doubt(tmp_path):
    """A rig's file is read by numpy's C parser; every number must be the double the cell-by-cell
    reader (float() of each cell) gives, bit for bit (both round each decimal correctly), on ragged
    columns (edge columns of different lengths), blanks around cells and every way of writing a number.
    Where a file needs the cell-by-cell reader's judgement (quotes, an empty cell before a column's
    end, a cell numpy does not read), the result or the error is that reader's."""
    from cosim import measured

    rng = np.random.default_rng(7)
    a = np.cumsum(rng.uniform(1e-5, 2e-5, 997))
    b = np.cumsum(rng.uniform(1e-5, 9e-5, 311)) * 1e3
    fmt = [lambda v: f"{v:.17g}", lambda v: repr(float(v)), lambda v: f" {v:.6e} ", lambda v: f"{v:+.9f}"]
    rows = [",".join([fmt[i % 4](a[i]), fmt[(i + 1) % 4](b[i]) if i < b.size else ""]) for i in range(a.size)]
    path = tmp_path / "edges.csv"
    path.write_text("# a rig's file\nencoder_in_edge_s, encoder_out_edge_s\n\n" + "\n".join(rows) + "\n")
    header = ["encoder_in_edge_s", "encoder_out_edge_s"]
    fast = measured._csv_columns_by_numpy("\n".join(rows) + "\n", header)
    slow = measured._csv_columns_cell_by_cell(rows, header, "edges.csv")
    assert fast is not None and fast.keys() == slow.keys()
    for k in header:
        assert fast[k].dtype == slow[k].dtype and np.array_equal(fast[k], slow[k]), k
    assert fast["encoder_out_edge_s"].size == b.size
    got = measured.read_columns(path, measured.ENCODER_COLUMNS)
    assert all(np.array_equal(got[k], slow[k]) for k in header)
    # the cell-by-cell reader decides: quoted cells, an empty cell inside a column, underscores (float() reads them)
    for doubt in (['"1.0",2', "3,4"], ["1,2", ",4", "5,6"], ["1_000,2", "3,4"], ["1,2", "# 3,4"], ["1,2", "3,4,5"]):
        assert measured._csv_columns_by_numpy("\n".join(doubt), ["x", "y"]) is None
    blanks = tmp_path / "blanks.csv"           # a column that ends in cells of blanks: read cell by cell
    blanks.write_text("encoder_in_edge_s,encoder_out_edge_s\n" + "\n".join(r + " " if r.endswith(",") else r
                                                                          for r in rows) + "\n")
    assert measured._csv_columns_by_numpy(blanks.read_text().split("\n", 1)[1], header) is None
    got = measured.read_columns(blanks, measured.ENCODER_COLUMNS)
    assert all(np.array_equal(got[k], slow[k]) for k in header)
    hole = tmp_path / "hole.csv"
    hole.write_text("encoder_in_edge_s,encoder_out_edge_s\n1,2\n,4\n5,6\n")
    with pytest.raises(MeasuredDataError, match="column 'encoder_in_edge_s' row 2 is empty"):
        measured.read_columns(hole, measured.ENCODER_COLUMNS)


def test_a_spec_with_a_byte_order_mark_is_read(tmp_path):
    _good_counts(tmp_path)
    spec = _spec(tmp_path, '[[recording]]\nlabel = "pitting"\nencoders = "enc.csv"\n')
    spec.write_bytes(b"\xef\xbb\xbf" + spec.read_bytes().replace(b"\n", b"\r\n"))   # Windows Notepad
    (entry,) = import_recordings(spec, tmp_path / "DS")["scenarios"]
    assert entry["params"]["fault_class"] == "pitting"


def test_the_accelerometer_time_column_aligns_it_on_the_encoder_clock(tmp_path):
    # counts and accelerometer on one DAQ clock that reads 5 s at the record's start; the accelerometer
    # starts 0.1 s before the encoders. A 50 Hz sine of phase 0 at t = 5.1 s must start the record.
    t = 5.1 + np.arange(400) / 10_000.0
    ci = np.floor(CPR * F_IN_HZ * (t - 5.1)).astype(np.int64)
    co = np.floor(CPR * F_IN_HZ * (t - 5.1) * Z1 / Z2).astype(np.int64)
    _csv(tmp_path / "enc.csv", ["time_s", "encoder_in_counts", "encoder_out_counts"], [t, ci, co], fmt="{:.10g}")
    ta = 5.0 + np.arange(2048) / 10_240.0
    _csv(tmp_path / "acc.csv", ["accel_time_s", "accel_m_per_s2"], [ta, np.sin(2 * np.pi * 50 * (ta - 5.1))],
         fmt="{:.17g}")
    spec = _spec(tmp_path, '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\naccelerometer = "acc.csv"\n')
    sc = ds.read_entry(tmp_path / "DS", import_recordings(spec, tmp_path / "DS")["scenarios"][0])
    k0 = int(np.ceil(0.1 * 10_240 - 1e-6))          # the first accelerometer sample at or after 5.1 s
    assert sc.meta["accel_offset_s"] == pytest.approx(k0 / 10_240 - 0.1, abs=1e-12)
    expected = np.sin(2 * np.pi * 50 * (sc["accel_time_s"] + sc.meta["accel_offset_s"]))
    np.testing.assert_allclose(sc["accel_m_per_s2"], expected, rtol=0, atol=1e-9)


def test_the_cli_refuses_in_one_line_with_status_2_and_imports_good_files(tmp_path):
    _good_counts(tmp_path)
    spec = _spec(tmp_path, '[[recording]]\nlabel = "pitting"\nencoders = "enc.csv"\n')
    cli = [sys.executable, "-m", "cosim.cli", "import"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    r = subprocess.run(cli + [str(spec), "--out", str(tmp_path / "DS")], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert "1 recordings" in r.stdout and "pitting 1" in r.stdout
    assert json.loads((tmp_path / "DS" / "manifest.json").read_text())["source"] == "measured"
    r = subprocess.run(cli + [str(spec), "--out", str(tmp_path / "DS")], capture_output=True, text=True, env=env)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "exists" in r.stderr
    (tmp_path / "enc.csv").write_text("encoder_in_counts,encoder_out_counts\n1,1\n2,zz\n")
    r = subprocess.run(cli + [str(spec), "--out", str(tmp_path / "DS2")], capture_output=True, text=True, env=env)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "'zz'" in r.stderr
    assert not (tmp_path / "DS2").exists()


# --------------------------------------------------------------------------------------------------
# the field's methods run on imported files


def _edges_with(te_fn, duration_s: float):
    """As `_edges`, with the output's lag `te_fn(theta_in)` (rad at the output) of the input angle."""
    w_in = 2 * np.pi * F_IN_HZ
    t_in = np.arange(int(duration_s * F_IN_HZ * CPR) + 1) * (2 * np.pi / CPR) / w_in
    w_out = w_in * Z1 / Z2
    k_out = np.arange(int(duration_s * F_IN_HZ * CPR * Z1 / Z2) + 1)
    t_out = k_out * (2 * np.pi / CPR) / w_out
    for _ in range(30):
        t_out = (k_out * (2 * np.pi / CPR) + te_fn(w_in * t_out)) / w_out
    return t_in, t_out


def test_tsa_and_indicators_on_imported_edges_find_the_faulty_tooth(tmp_path):
    from classifier import indicators
    from classifier.angle_domain import shaft_tsa

    pitch, tooth = 2 * np.pi / Z1, 17

    def te(theta_in, bump):                      # mesh ripple, plus a lag while tooth 17 is in contact
        phase = np.mod(theta_in, 2 * np.pi) - (tooth + 0.5) * pitch
        return 1e-6 * np.sin(Z1 * theta_in) + bump * np.exp(-0.5 * (phase / (0.15 * pitch)) ** 2)

    body = ""
    for name, bump in (("healthy", 0.0), ("broken", 3e-6)):
        t_in, t_out = _edges_with(lambda th: te(th, bump), 1.25)
        np.savez(tmp_path / f"{name}.npz", encoder_in_edge_s=t_in, encoder_out_edge_s=t_out)
        body += f'[[recording]]\nid = "{name}"\nlabel = "{name}"\nencoders = "{name}.npz"\n'
    m = import_recordings(_spec(tmp_path, body), tmp_path / "DS")
    fm4 = {}
    for e in m["scenarios"]:
        sc = ds.read_entry(tmp_path / "DS", e)
        r = shaft_tsa(sc, channel="te_timed_rad", shaft="pinion")
        assert r.revs_per_period == 3 and r.n_periods >= 3          # the rig's hunting period: 3 pinion turns
        fm4[e["recording_id"]] = indicators.fm4(indicators.difference_signal(r.signal, Z1, r.revs_per_period))
        if e["recording_id"] == "broken":
            assert indicators.faulty_tooth(r.signal, Z1, r.revs_per_period) == tooth
    assert fm4["broken"] > 2 * fm4["healthy"]


def test_a_trained_model_predicts_on_imported_recordings(tmp_path):
    """Train on a (synthetic, documented-format) dataset, then predict on the same encoders' counts
    exported to CSV and imported: the model reads the imported dataset like its own."""
    pytest.importorskip("torch")   # (train: the ml extra)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from classifier_fixtures import two_class_dataset
    from classifier.cli import main

    train_ds = two_class_dataset(tmp_path / "train", duration_s=2.0, difference=5.0)
    assert main(["train", "--data", str(train_ds), "--signal", "te", "--window", "1000", "--per-class", "40",
                 "--epochs", "2", "--out", str(tmp_path / "model")]) == 0
    manifest = json.loads((train_ds / "manifest.json").read_text())
    body = ""
    for e in manifest["scenarios"]:
        with np.load(train_ds / e["file"], allow_pickle=False) as z:
            ci, co = z["encoder_in_counts"], z["encoder_out_counts"]
        name = e["params"]["fault_class"]
        _csv(tmp_path / f"{name}.csv", ["encoder_in_counts", "encoder_out_counts"], [ci, co], fmt="{:d}")
        body += f'[[recording]]\nlabel = "{name}"\nencoders = "{name}.csv"\n'
    import_recordings(_spec(tmp_path, body), tmp_path / "MEASURED")
    assert main(["predict", "--model", str(tmp_path / "model"), "--data", str(tmp_path / "MEASURED"),
                 "--out", str(tmp_path / "p.csv")]) == 0
    rows = (tmp_path / "p.csv").read_text().splitlines()
    assert rows[0].startswith("scenario,start,true,predicted")
    truths = {r.split(",")[2] for r in rows[1:]}
    assert truths == {"healthy", "crack"} and all(r.split(",")[0].startswith("measured-") for r in rows[1:])


def test_epoch_time_stamps_are_uniform_to_their_own_resolution(tmp_path):
    """A DAQ that writes Unix time (1.7e9 s) resolves only ~2.4e-7 s in float64: its 1e-4 s steps are
    uniform to that, not to 1e-7 s."""
    t0 = 1.7e9
    rows = "".join(f"{t0 + i * 1e-4!r},{4 * i},{i + i // 3}\n" for i in range(40))
    (tmp_path / "enc.csv").write_text("time_s,encoder_in_counts,encoder_out_counts\n" + rows)
    spec = _spec(tmp_path, '[[recording]]\nlabel = "healthy"\nencoders = "enc.csv"\n')
    m = import_recordings(spec, tmp_path / "DS")
    assert m["scenarios"][0]["params"]["step_s"] == pytest.approx(1e-4, rel=1e-3)


# --------------------------------------------------------------------------------------------------
# the encoder's zero: recordings that start at different encoder positions


def _run_edges(duration_s: float):
    """Edge times of one run: input at constant 600 rpm, output lagging by a TE of pinion orders 50 (the
    mesh) and 20/3 (a pattern of the 3-revolution hunting period), A = 20 µrad each."""
    amp = 2e-5

    def te(t):
        rev = F_IN_HZ * t
        return amp * (np.sin(2 * np.pi * Z1 * rev) + np.sin(2 * np.pi * 20 / 3 * rev))

    w_in = 2 * np.pi * F_IN_HZ
    t_in = np.arange(int(duration_s * F_IN_HZ * CPR) + 1) * (2 * np.pi / CPR) / w_in
    w_out = w_in * Z1 / Z2
    k_out = np.arange(int(duration_s * F_IN_HZ * CPR * Z1 / Z2) + 1)
    t_out = k_out * (2 * np.pi / CPR) / w_out
    for _ in range(30):
        t_out = (k_out * (2 * np.pi / CPR) + te(t_out)) / w_out
    return t_in, t_out, amp


def _pinion_tsa(folder: Path):
    from classifier import angle_domain as ad
    from classifier.baseline import remove_shaft_orders

    sc = ds.load_dataset(folder)[0]
    t = ad.shaft_tsa(sc.arrays, sc.meta, "te_timed_rad", "pinion")
    return remove_shaft_orders(t.signal, t.revs_per_period)


@pytest.mark.parametrize("keys", ["first_count", "index_s"])
def test_two_files_of_one_run_align_with_the_encoder_zero_and_not_without(tmp_path, keys):
    """File A holds the run from its start (edge 0 at the shafts' zero), file B from 0.31 revolution later
    (pinion edge 12,345). With B's zero given (its first edges' counts, or the index pulses' times) the TSAs
    of the two agree to the time-interval method's interpolation (1 % of the TE); without, B counts its
    angle from its own first edge and its TSA is shifted by 0.31 revolution: as far off as the TE itself."""
    t_in, t_out, amp = _run_edges(1.5)
    j_in = 12_345
    j_out = int(np.searchsorted(t_out, t_in[j_in]))
    _csv(tmp_path / "a.csv", ["encoder_in_edge_s", "encoder_out_edge_s"], [t_in, t_out], fmt="{:.15e}")
    _csv(tmp_path / "b.csv", ["encoder_in_edge_s", "encoder_out_edge_s"], [t_in[j_in:], t_out[j_out:]], fmt="{:.15e}")
    if keys == "first_count":
        zero = f"encoder_in_first_count = {j_in}\nencoder_out_first_count = {j_out}\n"
    else:   # index pulses: the pinion's two revolutions in (edge 80,000), the gear's one revolution in
        zero = f"encoder_in_index_s = {float(t_in[2 * CPR])!r}\nencoder_out_index_s = {float(t_out[CPR])!r}\n"
    for name, body in (("A", 'encoders = "a.csv"\n'), ("B0", 'encoders = "b.csv"\n'),
                       ("B", 'encoders = "b.csv"\n' + zero)):
        import_recordings(_spec(tmp_path, '[[recording]]\nlabel = "healthy"\n' + body), tmp_path / name)
    a, b0, b = (_pinion_tsa(tmp_path / n) for n in ("A", "B0", "B"))
    rms = lambda x: float(np.sqrt(np.mean(x ** 2)))          # noqa: E731
    te_rms = rms(a)
    assert te_rms > 0.5 * amp
    assert rms(b - a) < 0.02 * te_rms, rms(b - a) / te_rms
    assert rms(b0 - a) > 0.5 * te_rms, rms(b0 - a) / te_rms
    assert ds.load_dataset(tmp_path / "B")[0].meta["encoder_zero"]["in"] == f"encoder_in_{keys}"


def test_counts_take_their_zero_from_the_index_pulses_whole_revolutions_from_the_gear(tmp_path):
    """A counter reset at an arbitrary position: with the counters' readings at the index pulses the
    counts become the shafts' angles from their zeros, the pinion's revolution fixed by the gear's index
    (its 3-revolution hunting period then starts where it did), to the count."""
    t = np.arange(12_000) / 10_000.0
    ci = np.floor(CPR * F_IN_HZ * t).astype(np.int64)
    co = np.floor(CPR * F_IN_HZ * t * Z1 / Z2 - 3.3 * np.sin(2 * np.pi * 20 * t)).astype(np.int64)
    s = 3_210
    ci_b, co_b = ci[s:] - ci[s], co[s:] - co[s]               # a counter reset at sample s
    np.savez(tmp_path / "b.npz", encoder_in_counts=ci_b, encoder_out_counts=co_b)
    # the pinion's index read one revolution after some later pass, the gear's at its next pass
    idx_in, idx_out = -ci[s] + 5 * CPR, -co[s] + CPR
    spec = _spec(tmp_path, f'[[recording]]\nlabel = "healthy"\nencoders = "b.npz"\nencoder_in_index_count = {idx_in}\n'
                           f'encoder_out_index_count = {idx_out}\n')
    m = import_recordings(spec, tmp_path / "B")
    sc = ds.read_entry(tmp_path / "B", m["scenarios"][0])
    d_in, d_out = sc["encoder_in_counts"] - ci[s:], sc["encoder_out_counts"] - co[s:]
    assert np.all(d_out == d_out[0]) and d_out[0] % CPR == 0           # the gear: whole revolutions off
    assert np.all(d_in == d_out[0] * Z2 // Z1)                         # the pinion: the same hunting period
    with pytest.raises(MeasuredDataError, match="give at most one of encoder_in_first_count, encoder_in_index_count"):
        import_recordings(_spec(tmp_path, '[[recording]]\nlabel = "healthy"\nencoders = "b.npz"\n'
                                          'encoder_in_first_count = 0\nencoder_in_index_count = 3\n'), tmp_path / "C")
    with pytest.raises(MeasuredDataError, match="encoder_in_index_s goes with edge time-stamps"):
        import_recordings(_spec(tmp_path, '[[recording]]\nlabel = "healthy"\nencoders = "b.npz"\n'
                                          'encoder_in_index_s = 0.1\n'), tmp_path / "C")
    assert not (tmp_path / "C").exists()


def test_an_import_carries_no_simulator_default_and_says_measured(tmp_path):
    """Every parameter an import writes is a fact of the recording or the spec: none of the twin's
    simulation settings (grade, scatter, drive ripple, drag, settle time, encoder errors, runout), no FMU
    GUIDs, no accelerometer rate or voltage that was not given; ``clipped_fraction`` from the spec's range."""
    t = np.arange(4000) / 10_000.0
    ci = np.floor(CPR * F_IN_HZ * t).astype(np.int64)
    co = np.floor(CPR * F_IN_HZ * t * Z1 / Z2).astype(np.int64)
    np.savez(tmp_path / "enc.npz", encoder_in_counts=ci, encoder_out_counts=co)
    acc = 30.0 * np.sin(2 * np.pi * MESH_HZ * np.arange(4096) / 10_240.0)
    acc[:41] = 25.0                                                     # 41 samples at the range
    np.savez(tmp_path / "acc.npz", accel_m_per_s2=acc)
    rig = f"z1 = {Z1}\nz2 = {Z2}\nencoder_counts_per_rev = {CPR}\nfs_hz = 10000\nspeed_rpm = 600\nload_Nm = 10\n"
    spec = _spec(tmp_path, '[[recording]]\nlabel = "healthy"\nencoders = "enc.npz"\nrecorded_utc = 2026-03-01T14:05:00Z\n'
                           '[[recording]]\nlabel = "broken"\nencoders = "enc.npz"\naccelerometer = "acc.npz"\n'
                           'accel_fs_hz = 10240\naccel_range_m_per_s2 = 25.0\n', rig=rig)
    m = import_recordings(spec, tmp_path / "DS")
    allowed = {"preset", "fault", "fault_class", "severity_pct", "speed_rpm", "load_Nm", "duration_s", "seed",
               "step_s", "encoder_ppr", "pinion_specimen", "gear_specimen", "mounting"}
    for e in m["scenarios"]:
        assert set(e["params"]) <= allowed, set(e["params"]) - allowed
        assert not set(ds.SIMULATOR_PARAMS) & set(e["params"]) and e["params"]["preset"] == "measured"
        sc = ds.read_entry(tmp_path / "DS", e)
        assert sc.meta["source"] == "measured" and "fmu_guids" not in sc.meta
        assert sc.meta["params"] == e["params"]
    healthy, broken = (ds.read_entry(tmp_path / "DS", e) for e in m["scenarios"])
    assert "accel_fs_hz" not in healthy.meta and healthy.meta["clipped_fraction"] is None
    assert healthy.meta["recorded_utc"] == "2026-03-01T14:05:00+00:00"
    n = broken["accel_m_per_s2"].size
    assert broken.meta["clipped_fraction"] == {"accel_m_per_s2": pytest.approx((41 + np.sum(np.abs(acc[41:n]) >= 25.0)) / n)}
    assert broken.meta["clipped_fraction"]["accel_m_per_s2"] > 0.2     # the sine's crests beyond 25 of 30 too
    assert broken.meta["channel_range"] == {"accel_m_per_s2": [-25.0, 25.0]} and "channel_range" not in healthy.meta
    with pytest.raises(MeasuredDataError, match="recorded_utc must be an ISO 8601"):
        import_recordings(_spec(tmp_path, '[[recording]]\nlabel = "healthy"\nencoders = "enc.npz"\n'
                                          'recorded_utc = "yesterday"\n', rig=rig), tmp_path / "X")
    # the twin's own recordings say so
    p = ds.normalise_params({"preset": "rig", "fault": "healthy", "speed_rpm": 600, "load_Nm": 0, "duration_s": 0.1,
                             "seed": 0})
    assert ds.scenario_meta(p)["source"] == "twin" and p["run_scatter"] is True
