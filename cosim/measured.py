"""Measured recordings of a real rig into the dataset format (docs/measured.md).

A user's own rig files (encoder counts or encoder edge time-stamps of both shafts, accelerometer
samples) become a gearte dataset (docs/dataset.md: one verified ``.npz`` per recording, a manifest
with sha256 checksums), so that the angle-domain indicators, baseline comparison and trained
classifiers run on them exactly as on the twin's recordings.

The import is described by one TOML file (the *import spec*): the facts of the rig (teeth, encoder
resolution, rates) once under ``[rig]``, then one ``[[recording]]`` table per recording naming its
files and its label. Data files hold columns only; a column's name says its quantity and unit:

| column | unit | meaning |
|---|---|---|
| ``time_s`` | s | sample times of the encoder table (optional; checked uniform, gives ``fs_hz``) |
| ``encoder_in_counts``, ``encoder_out_counts`` | count | counts of the input (pinion) / output (gear) shaft encoders, sampled at ``fs_hz`` |
| ``encoder_in_edge_s``, ``encoder_out_edge_s`` | s | time-stamps of every counted edge (quadrature edge) of each encoder, increasing; the two columns may differ in length (empty cells at the end in CSV) |
| ``accel_time_s`` | s | sample times of the accelerometer table (optional; gives ``accel_fs_hz``) |
| ``accel_m_per_s2`` / ``accel_g`` / ``accel_V`` | m/s², g, V | accelerometer samples (``accel_V`` needs ``accel_sensitivity_V_per_m_per_s2``) |

A file is a CSV (a header line of column names, then one number per cell; lines starting with ``#``
are comments) or an NPZ (one 1-D array per column, ``np.savez``). Everything is checked before
anything is written: a bad file or value is one `MeasuredDataError` line naming the file, the column
(and the row) or the key, and the output folder is left as it was.

Example
-------
>>> import tempfile, pathlib, numpy as np
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> t = np.arange(20_000) / 10_000.0                        # 2 s at 10 kHz, 600 rpm
>>> counts_in = np.floor(40_000 * 10.0 * t).astype(int)
>>> counts_out = np.floor(40_000 * 10.0 * t * 50 / 150).astype(int)
>>> np.savez(d / "enc.npz", encoder_in_counts=counts_in, encoder_out_counts=counts_out)
>>> _ = (d / "spec.toml").write_text('''
... [rig]
... z1 = 50
... z2 = 150
... encoder_counts_per_rev = 40000
... fs_hz = 10000
... [[recording]]
... label = "healthy"
... speed_rpm = 600
... load_Nm = 10
... encoders = "enc.npz"
... ''')
>>> report = import_recordings(d / "spec.toml", d / "DATASET")
>>> [e["params"]["fault_class"] for e in report["scenarios"]]
['healthy']
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim import dataset as ds
from cosim import sensors
from cosim.outpaths import check_output_dir
from cosim.scenario import Scenario

SOURCE_PRESET = ds.MEASURED_PRESET
"""The ``preset`` of an imported recording's parameters (it names no twin preset)."""
LABELS = (*ds.FAULT_CLASSES, "unknown")
"""Labels a recording may carry: the five classes, or ``unknown`` (a recording to diagnose)."""
ACCEL_UNITS_TO_M_PER_S2 = {"accel_m_per_s2": 1.0, "accel_g": 9.80665}
"""Accelerometer columns in physical units and their factor to m/s² (standard gravity, ISO 80000-3)."""
RIG_KEYS: dict[str, tuple[type, tuple[float, float]]] = {
    "z1": (int, (1, 1000)),
    "z2": (int, (1, 1000)),
    "encoder_counts_per_rev": (int, (1, 2**31 - 1)),
    "fs_hz": (float, (1.0, 1e7)),
    "accel_fs_hz": (float, (1.0, 1e7)),
    "accel_sensitivity_V_per_m_per_s2": (float, (1e-9, 1e3)),
    "accel_start_s": (float, (-1e6, 1e6)),
    "speed_rpm": (float, (1e-3, 1e5)),
    "load_Nm": (float, (0.0, 1e5)),
    "seed": (int, (0, 2**32 - 1)),
    "pinion_specimen": (int, (0, 2**32 - 1)),
    "gear_specimen": (int, (0, 2**32 - 1)),
    "mounting": (int, (0, 2**32 - 1)),
    "encoder_in_first_count": (int, (-2**53, 2**53)),
    "encoder_out_first_count": (int, (-2**53, 2**53)),
    "encoder_in_index_count": (int, (-2**53, 2**53)),
    "encoder_out_index_count": (int, (-2**53, 2**53)),
    "encoder_in_index_s": (float, (-1e12, 1e12)),
    "encoder_out_index_s": (float, (-1e12, 1e12)),
    "accel_range_m_per_s2": (float, (1e-6, 1e9)),
}
"""Numeric keys of ``[rig]`` and ``[[recording]]`` (a recording's value overrides the rig's): type and
allowed closed range. ``seed`` is the repeat number of a measurement of the same gears and mounting
(two recordings of one specimen differ in it); ``accel_start_s`` is the accelerometer's first sample
time on the encoder record's clock (default 0: both start together).

The encoder's zero (`ENCODER_ZERO_KEYS`, per shaft, at most one of them): ``encoder_<s>_first_count``
is the count, from the shaft's zero, of the file's first sample (counts) or first edge (edge
time-stamps); ``encoder_<s>_index_count`` the counter's reading at the index pulse (counts);
``encoder_<s>_index_s`` the index pulse's time-stamp on the edges' clock (edges; the zero is the first
edge at or after it). Without one, counts are taken as they are and edges are counted from the
file's first edge, so two files of one gear that start at different encoder positions do not align.
``accel_range_m_per_s2`` is the accelerometer chain's full scale (the smaller of the sensor's range
and the DAQ's at the sensitivity): ``meta_json.channel_range`` is then ``[-range, range]`` and
``meta_json.clipped_fraction`` the fraction of samples at or beyond it."""
ENCODER_ZERO_KEYS = {s: (f"encoder_{s}_first_count", f"encoder_{s}_index_count", f"encoder_{s}_index_s")
                     for s in ("in", "out")}
"""Per shaft, the spec keys that fix the encoder's zero (at most one each)."""
RECORDING_KEYS = ("id", "label", "encoders", "accelerometer", "baseline_of", "recorded_utc", *RIG_KEYS)
"""Keys a ``[[recording]]`` table may hold (``recorded_utc``: when it was recorded, an ISO 8601 date and
time or a TOML date-time, kept as ``meta_json.recorded_utc``: the order of `gear-classify monitor trend`)."""
REQUIRED = ("z1", "z2", "encoder_counts_per_rev", "speed_rpm", "load_Nm")
ENCODER_COLUMNS = ("time_s", "encoder_in_counts", "encoder_out_counts", "encoder_in_edge_s", "encoder_out_edge_s")
ACCEL_COLUMNS = ("accel_time_s", "accel_m_per_s2", "accel_g", "accel_V")
MIN_SAMPLES = 16
MAX_SAMPLES = 2**27
"""Most samples the edge time-stamps of one recording may be sampled into (3.7 h at 10 kHz; each
channel of that length is 1 GiB of float64)."""


class MeasuredDataError(ValueError):
    """A measured file or import spec that cannot be imported (the message names the file and what)."""


# ---------------------------------------------------------------------------------------------------
# reading columns


def _float_column(name: str, cells: list[str], where: str) -> np.ndarray:
    try:
        return np.array(cells, dtype=float)
    except ValueError:
        for i, c in enumerate(cells):
            try:
                float(c)
            except ValueError:
                raise MeasuredDataError(f"{where}: column {name!r} row {i + 1}: {c!r} is not a number") from None
        raise


def _csv_header_and_body(text: str) -> tuple[str | None, str]:
    """The first line of a CSV text that is neither blank nor a comment (``#``), and the text after it."""
    pos = 0
    while pos < len(text):
        end = text.find("\n", pos)
        end = len(text) if end < 0 else end
        line = text[pos:end]
        if line.strip() and not line.lstrip().startswith("#"):
            return line, text[end + 1:]
        pos = end + 1
    return None, ""


def read_columns(path: Path, allowed: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The columns of a CSV or NPZ data file, as float64 arrays (names checked against `allowed`).

    CSV: comment lines (``#``) and blank lines skipped, the first other line is the header; empty
    cells may only end a column (edge columns of different lengths)."""
    where = str(path)
    if not path.exists():
        raise MeasuredDataError(f"{where}: no such file")
    if not path.is_file():
        raise MeasuredDataError(f"{where}: not a file (a data file must be a .csv or .npz file)")
    suffix = path.suffix.lower()
    cols: dict[str, np.ndarray] = {}
    if suffix == ".npz":
        import zipfile

        if not zipfile.is_zipfile(path):
            raise MeasuredDataError(f"{where}: not an .npz file (an .npz is a zip of .npy arrays, as np.savez writes)")
        try:
            with np.load(path, allow_pickle=False) as z:
                for k in z.files:
                    a = z[k]
                    if a.ndim != 1:
                        raise MeasuredDataError(f"{where}: column {k!r} must be a 1-D array, got shape {a.shape}")
                    if not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
                        raise MeasuredDataError(f"{where}: column {k!r} must hold real numbers (an integer or float "
                                                f"array), got dtype {a.dtype}")
                    cols[k] = a.astype(float)
        except MeasuredDataError:
            raise
        except (ValueError, OSError, EOFError) as exc:
            raise MeasuredDataError(f"{where}: not a readable .npz file ({str(exc).splitlines()[0]})") from None
    elif suffix in (".csv", ".txt"):
        try:
            text = path.read_text(encoding="utf-8-sig")
        except UnicodeDecodeError as exc:
            raise MeasuredDataError(f"{where}: not UTF-8 text (byte {exc.start})") from None
        header_line, body = _csv_header_and_body(text)
        if header_line is None:
            raise MeasuredDataError(f"{where}: no header line (a CSV needs a line of column names)")
        header = [h.strip() for h in next(csv.reader([header_line]))]
        sep = next((c for c in ";\t|" if len(header) == 1 and c in header[0]), None)
        if sep is not None:
            raise MeasuredDataError(f"{where}: the header {header[0]!r} is one column: cells must be separated by "
                                    f"commas, not {sep!r} (and decimals written with a point)")
        if "" in header:
            raise MeasuredDataError(f"{where}: column {header.index('') + 1} of the header has no name (a trailing "
                                    f"comma?)")
        if len(set(header)) != len(header):
            dup = next(h for h in header if header.count(h) > 1)
            raise MeasuredDataError(f"{where}: column {dup!r} appears twice in the header")
        fast = _csv_columns_by_numpy(body, header)
        if fast is not None:
            cols.update(fast)
        else:
            lines = [ln for ln in body.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
            cols.update(_csv_columns_cell_by_cell(lines, header, where))
    else:
        raise MeasuredDataError(f"{where}: a data file must be .csv or .npz, got {suffix or 'no suffix'!r}")
    unknown = [k for k in cols if k not in allowed]
    if unknown:
        raise MeasuredDataError(f"{where}: column {unknown[0]!r} is not one of {', '.join(allowed)}")
    for k, a in cols.items():
        if a.size and not np.all(np.isfinite(a)):
            i = int(np.flatnonzero(~np.isfinite(a))[0])
            raise MeasuredDataError(f"{where}: column {k!r} row {i + 1} is {float(a[i])!r} (values must be finite)")
    return cols


def _nan_for_empty_cells(body: str) -> str:
    """`body` with ``nan`` in every empty cell (nothing between two commas, or a comma and a line's
    start or end: ragged columns); a cell of blanks stays as it is (numpy refuses it)."""
    if body.startswith(","):
        body = "nan" + body
    body = body.replace("\n,", "\nnan,").replace(",,", ",nan,").replace(",,", ",nan,").replace(",\n", ",nan\n")
    return body + "nan" if body.endswith(",") else body


def _csv_columns_by_numpy(body: str, header: list[str]) -> dict[str, np.ndarray] | None:
    """The columns of a CSV body (the text after the header line) by numpy's C parser (a rig's file of
    millions of cells in a fraction of a second), or None where the cell-by-cell reader must decide:
    comments or quotes in the body, the text ``nan``, a row whose cell count differs, a cell numpy
    does not read, an empty cell before a column's end. Empty cells are read as NaN (the text holds
    no NaN of its own), so a column ends at its last non-NaN value; the numbers are the correctly
    rounded doubles float() gives."""
    if not body.strip() or any(c in body for c in '"#') or "nan" in body.lower():
        return None
    body = _nan_for_empty_cells(body)
    try:
        table = np.loadtxt(io.StringIO(body), delimiter=",", dtype=float, ndmin=2, comments=None)
    except ValueError:
        return None
    if table.shape[1] != len(header):
        return None
    cols = {}
    for name, col in zip(header, table.T):
        filled = np.flatnonzero(~np.isnan(col))
        n = int(filled[-1]) + 1 if filled.size else 0
        if filled.size != n:
            return None
        cols[name] = np.ascontiguousarray(col[:n])
    return cols


def _csv_columns_cell_by_cell(body: list[str], header: list[str], where: str) -> dict[str, np.ndarray]:
    """The body's columns cell by cell (csv's quoting rules), each error named by file, column and row."""
    cols = {}
    rows = list(csv.reader(io.StringIO("\n".join(body))))
    for i, r in enumerate(rows):
        if len(r) != len(header):
            raise MeasuredDataError(f"{where}: row {i + 1} has {len(r)} cells, the header {len(header)}")
    for j, name in enumerate(header):
        cells = [r[j].strip() for r in rows]
        n = len(cells)
        while n and cells[n - 1] == "":
            n -= 1
        if "" in cells[:n]:
            i = cells.index("")
            raise MeasuredDataError(f"{where}: column {name!r} row {i + 1} is empty (only the end of a "
                                    f"column may be empty)")
        cols[name] = _float_column(name, cells[:n], where)
    return cols


def _rate_from_times(t: np.ndarray, name: str, where: str) -> float:
    if t.size < 2:
        raise MeasuredDataError(f"{where}: column {name!r} needs at least 2 samples")
    dt = np.diff(t)
    step = float(np.median(dt))
    if not step > 0:
        raise MeasuredDataError(f"{where}: column {name!r} must increase")
    # 0.1 % of the step, or a few ulps of the times themselves (epoch time-stamps, ~1.7e9 s, resolve
    # only ~2.4e-7 s in float64)
    tol = max(1e-3 * step, 8.0 * np.finfo(float).eps * float(np.max(np.abs(t))))
    bad = np.flatnonzero(np.abs(dt - step) > tol)
    if bad.size:
        i = int(bad[0])
        raise MeasuredDataError(f"{where}: column {name!r} is not uniformly sampled: row {i + 2} is "
                                f"{dt[i]:.6g} s after row {i + 1}, the median step is {step:.6g} s")
    return (t.size - 1) / float(t[-1] - t[0])       # over the whole record: the rounding of each time averages out


def _rate_tolerance(t: np.ndarray) -> float:
    """Relative uncertainty of a rate from time-stamps `t`: 1e-6, or the times' own resolution over
    the record's span (epoch time-stamps resolve ~2.4e-7 s)."""
    return max(1e-6, 4.0 * np.finfo(float).eps * float(np.max(np.abs(t))) / float(t[-1] - t[0]))


def _resolve_rate(cols: dict, time_col: str, key: str, spec_value: float | None, where: str) -> float:
    from_t = _rate_from_times(cols[time_col], time_col, where) if time_col in cols else None
    if spec_value is None and from_t is None:
        raise MeasuredDataError(f"{where}: no {key}: give {key} in the spec or a {time_col!r} column")
    if spec_value is not None and from_t is not None and \
            abs(from_t - spec_value) > _rate_tolerance(cols[time_col]) * spec_value:
        raise MeasuredDataError(f"{where}: column {time_col!r} gives {from_t:.9g} Hz but {key} = {spec_value:g}")
    return float(spec_value if spec_value is not None else from_t)


# ---------------------------------------------------------------------------------------------------
# encoders: counts, or edge time-stamps


def _integer_counts(a: np.ndarray, name: str, where: str) -> np.ndarray:
    if not np.all(a == np.rint(a)):
        i = int(np.flatnonzero(a != np.rint(a))[0])
        raise MeasuredDataError(f"{where}: column {name!r} row {i + 1} is {float(a[i])!r} (counts must be whole "
                                f"numbers)")
    if np.any(np.abs(a) > 2.0**53):
        raise MeasuredDataError(f"{where}: column {name!r} exceeds 2**53 counts")
    return a.astype(np.int64)


def _check_no_wrap(c: np.ndarray, cpr: int, name: str, where: str) -> None:
    """Refuse a count column that jumps back by more than half a revolution against its direction of
    rotation between two samples: a hardware counter that wrapped around (16 or 32 bit)."""
    d = np.diff(c)
    direction = np.sign(np.median(d))
    if direction == 0:
        return
    bad = np.flatnonzero((np.sign(d) == -direction) & (np.abs(d) > cpr / 2))
    if bad.size:
        i = int(bad[0])
        raise MeasuredDataError(f"{where}: column {name!r} jumps by {int(d[i])} counts from row {i + 1} to row "
                                f"{i + 2}, more than half a revolution against the rotation (a counter that wrapped "
                                f"around? unwrap it first)")


def counts_from_edges(edge_times_s: np.ndarray, sample_times_s: np.ndarray) -> np.ndarray:
    """Counts at each sample time: the number of edges at or before it, minus one (count 0 at the
    first edge). Edge times increasing (s)."""
    return np.searchsorted(edge_times_s, sample_times_s, side="right").astype(np.int64) - 1


def timed_counts_from_edges(edge_times_s: np.ndarray, sample_times_s: np.ndarray) -> np.ndarray:
    """Angle in counts at each sample time by the time-interval method: the last edge's count plus the
    time since it over the last edge period (at most 1), as `cosim.sensors.encoder_timed_angle_rad`
    does for the twin. Needs at least two edges at or before every sample time."""
    k = counts_from_edges(edge_times_s, sample_times_s)
    if np.any(k < 1):
        raise ValueError("every sample time needs two edges at or before it")
    t_last = edge_times_s[k]
    period = t_last - edge_times_s[k - 1]
    frac = np.minimum((sample_times_s - t_last) / period, 1.0)
    return k + frac


def _check_edges(e: np.ndarray, name: str, where: str) -> None:
    if e.size < 3:
        raise MeasuredDataError(f"{where}: column {name!r} needs at least 3 edges, got {e.size}")
    d = np.diff(e)
    if np.any(d <= 0):
        i = int(np.flatnonzero(d <= 0)[0])
        raise MeasuredDataError(f"{where}: column {name!r} row {i + 2} ({float(e[i + 1])!r} s) is not after row "
                                f"{i + 1} ({float(e[i])!r} s): edge times must increase (one direction of rotation)")


@dataclass(frozen=True)
class _Encoders:
    arrays: dict[str, np.ndarray]
    fs_hz: float
    t0_s: float            # the record's time zero on the encoder clock
    source: str            # "counts" | "edges"


def _encoders(cols: dict, rig: dict, where: str, accel_grid: tuple[float, float] | None) -> _Encoders:
    has_counts = "encoder_in_counts" in cols or "encoder_out_counts" in cols
    has_edges = "encoder_in_edge_s" in cols or "encoder_out_edge_s" in cols
    if has_counts == has_edges:
        raise MeasuredDataError(f"{where}: give either columns encoder_in_counts and encoder_out_counts, or "
                                f"encoder_in_edge_s and encoder_out_edge_s" + (" (not both)" if has_counts else ""))
    z1, z2, cpr = rig["z1"], rig["z2"], rig["encoder_counts_per_rev"]
    kind = "counts" if has_counts else "edge_s"
    for s in ("in", "out"):
        if f"encoder_{s}_{kind}" not in cols:
            raise MeasuredDataError(f"{where}: column 'encoder_{s}_{kind}' is missing (both shafts are needed)")
    if has_counts:
        ci = _integer_counts(cols["encoder_in_counts"], "encoder_in_counts", where)
        co = _integer_counts(cols["encoder_out_counts"], "encoder_out_counts", where)
        if ci.size != co.size:
            raise MeasuredDataError(f"{where}: columns 'encoder_in_counts' ({ci.size}) and 'encoder_out_counts' "
                                    f"({co.size}) differ in length")
        if "time_s" in cols and cols["time_s"].size != ci.size:
            raise MeasuredDataError(f"{where}: column 'time_s' has {cols['time_s'].size} rows, the counts {ci.size}")
        fs = _resolve_rate(cols, "time_s", "fs_hz", rig.get("fs_hz"), where)
        t0 = float(cols["time_s"][0]) if "time_s" in cols else 0.0
        if ci.size < MIN_SAMPLES:
            raise MeasuredDataError(f"{where}: {ci.size} encoder samples; at least {MIN_SAMPLES} are needed")
        for name, c in (("encoder_in_counts", ci), ("encoder_out_counts", co)):
            _check_no_wrap(c, cpr, name, where)
        shift = _zero_shift(rig, "counts", {"in": ci[0], "out": co[0]}, None, where)
        ci, co = ci + shift["in"], co + shift["out"]
        arrays = {"encoder_in_counts": ci, "encoder_out_counts": co,
                  "te_count_rad": sensors.measured_te_rad(ci, co, z1, z2, cpr)}
        return _Encoders(arrays, fs, t0, "counts")
    if "time_s" in cols:
        raise MeasuredDataError(f"{where}: column 'time_s' goes with counts; edge time-stamps are their own times")
    ei, eo = cols["encoder_in_edge_s"], cols["encoder_out_edge_s"]
    _check_edges(ei, "encoder_in_edge_s", where)
    _check_edges(eo, "encoder_out_edge_s", where)
    if rig.get("fs_hz") is None:
        raise MeasuredDataError(f"{where}: fs_hz is needed with edge time-stamps (the rate at which the "
                                f"dataset samples the encoder angles)")
    fs = float(rig["fs_hz"])
    start, end = max(ei[1], eo[1]), min(ei[-1], eo[-1])
    if accel_grid is not None:   # put time zero on an accelerometer sample: both channels then align exactly
        a0, fa = accel_grid
        t0 = a0 + math.ceil((start - a0) * fa - 1e-9) / fa
    else:
        t0 = start
    span = (end - t0) * fs
    if not span < MAX_SAMPLES:
        raise MeasuredDataError(f"{where}: the two encoders' edges overlap for {end - start:.6g} s, {span:.3g} "
                                f"samples at fs_hz = {fs:g}: more than the {MAX_SAMPLES} a recording may hold "
                                f"(split the record or lower fs_hz)")
    n = int(math.floor(span + 1e-9)) + 1
    if n < MIN_SAMPLES:
        raise MeasuredDataError(f"{where}: the two encoders' edges overlap for {max(end - start, 0):.3g} s, "
                                f"fewer than {MIN_SAMPLES} samples at fs_hz = {fs:g}")
    t = t0 + np.arange(n) / fs
    ci, co = counts_from_edges(ei, t), counts_from_edges(eo, t)
    ti, to = timed_counts_from_edges(ei, t), timed_counts_from_edges(eo, t)
    shift = _zero_shift(rig, "edges", {"in": ci[0], "out": co[0]}, {"in": ei, "out": eo}, where)
    ci, co = ci + shift["in"], co + shift["out"]
    ti, to = ti + shift["in"], to + shift["out"]
    arrays = {"encoder_in_counts": ci, "encoder_out_counts": co,
              "te_count_rad": sensors.measured_te_rad(ci, co, z1, z2, cpr),
              "te_timed_rad": (ti * (z1 / z2) - to) * (2.0 * np.pi / cpr)}
    return _Encoders(arrays, fs, t0, "edges")


def _zero_shift(rig: dict, kind: str, first: dict[str, int], edges: dict[str, np.ndarray] | None,
                where: str) -> dict[str, int]:
    """Counts to add to each shaft's counts so that count 0 is the shaft's zero (`ENCODER_ZERO_KEYS`).

    ``first``: each shaft's count at the record's first sample as read (counts: the file's; edges:
    counted from the file's first edge, 0). An index pulse fixes a shaft's zero within one
    revolution only; the pinion's whole revolutions are then taken from the gear's zero when that is
    known (the revolution in which both stand at their zeros is the hunting period's origin), else
    left as counted."""
    cpr, z1, z2 = int(rig["encoder_counts_per_rev"]), int(rig["z1"]), int(rig["z2"])
    shift, by_index = {}, {}
    for s, (k_first, k_index, k_time) in ENCODER_ZERO_KEYS.items():
        given = [k for k in (k_first, k_index, k_time) if rig.get(k) is not None]
        if len(given) > 1:
            raise MeasuredDataError(f"{where}: give at most one of {', '.join(given)} (each fixes the encoder's zero)")
        col = f"encoder_{s}_edge_s" if kind == "edges" else f"encoder_{s}_counts"
        shift[s], by_index[s] = 0, False
        if not given:
            continue
        k = given[0]
        if k == k_first:
            file_first = int(first[s]) if kind == "counts" else 0       # edges: the first edge is edge 0
            shift[s] = int(rig[k]) - file_first
        elif k == k_index:
            if kind != "counts":
                raise MeasuredDataError(f"{where}: {k} goes with count columns; with edge time-stamps give {k_time} "
                                        f"(the index pulse's time) or {k_first}")
            shift[s], by_index[s] = -int(rig[k]), True
        else:
            if kind != "edges":
                raise MeasuredDataError(f"{where}: {k} goes with edge time-stamps; with counts give {k_index} (the "
                                        f"counter's reading at the index pulse) or {k_first}")
            e = edges[s]
            j0 = int(np.searchsorted(e, float(rig[k]), side="left"))
            if j0 >= e.size:
                raise MeasuredDataError(f"{where}: {k} = {rig[k]!r} s is after the last edge of column {col!r} "
                                        f"({float(e[-1])!r} s)")
            shift[s], by_index[s] = -j0, True
    if by_index["in"] and any(rig.get(k) is not None for k in ENCODER_ZERO_KEYS["out"]):
        c_in, c_out = int(first["in"]) + shift["in"], int(first["out"]) + shift["out"]
        shift["in"] += cpr * int(round((c_out * z2 / z1 - c_in) / cpr))
    return shift


def _accelerometer(cols: dict, rig: dict, where: str) -> tuple[np.ndarray, float]:
    present = [c for c in ("accel_m_per_s2", "accel_g", "accel_V") if c in cols]
    if len(present) != 1:
        raise MeasuredDataError(f"{where}: give exactly one of the columns accel_m_per_s2, accel_g, accel_V"
                                + (f" (got {', '.join(present)})" if present else ""))
    name = present[0]
    x = cols[name]
    if name == "accel_V":
        sens = rig.get("accel_sensitivity_V_per_m_per_s2")
        if sens is None:
            raise MeasuredDataError(f"{where}: column 'accel_V' needs accel_sensitivity_V_per_m_per_s2 in the spec")
        with np.errstate(over="ignore"):
            a = x / sens
    else:
        with np.errstate(over="ignore"):
            a = x * ACCEL_UNITS_TO_M_PER_S2[name]
    if not np.all(np.isfinite(a)):
        i = int(np.flatnonzero(~np.isfinite(a))[0])
        raise MeasuredDataError(f"{where}: column {name!r} row {i + 1} is {float(x[i])!r}: beyond any float in m/s²")
    if "accel_time_s" in cols and cols["accel_time_s"].size != a.size:
        raise MeasuredDataError(f"{where}: column 'accel_time_s' has {cols['accel_time_s'].size} rows, "
                                f"{name!r} {a.size}")
    fa = _resolve_rate(cols, "accel_time_s", "accel_fs_hz", rig.get("accel_fs_hz"), where)
    if a.size < MIN_SAMPLES:
        raise MeasuredDataError(f"{where}: {a.size} accelerometer samples; at least {MIN_SAMPLES} are needed")
    return a, fa


def _accel_start(rec: dict, acc_cols: dict, enc_cols: dict, accel_fs_hz: float, where: str) -> float:
    """The accelerometer's first sample time on the encoder clock (s): ``accel_start_s``, else the first
    ``accel_time_s`` (the clock of the encoder file's ``time_s`` or edge time-stamps), else the encoder
    clock's origin: the first ``time_s`` (0 without one, and for edge time-stamps), a DAQ that starts
    both together."""
    given = rec.get("accel_start_s")
    t = acc_cols.get("accel_time_s")
    if t is not None and t.size:
        if given is not None and abs(given - t[0]) > 0.5 / accel_fs_hz:
            raise MeasuredDataError(f"{where}: column 'accel_time_s' starts at {float(t[0]):.9g} s but "
                                    f"accel_start_s = {given:.9g} s (give one of them)")
        return float(t[0])
    if given is not None:
        return float(given)
    t_enc = enc_cols.get("time_s")
    return float(t_enc[0]) if t_enc is not None and t_enc.size else 0.0


# ---------------------------------------------------------------------------------------------------
# the spec


def _number(key: str, value: Any, where: str) -> float | int:
    typ, (lo, hi) = RIG_KEYS[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MeasuredDataError(f"{where}: {key} must be a number in [{lo:g}, {hi:g}], got {value!r}")
    if typ is int and value != int(value):
        raise MeasuredDataError(f"{where}: {key} must be a whole number in [{lo:g}, {hi:g}], got {value!r}")
    if not (math.isfinite(value) and lo <= value <= hi):
        raise MeasuredDataError(f"{where}: {key} must be in [{lo:g}, {hi:g}], got {value!r}")
    return typ(value)


def _timestamp(value: Any, where: str) -> str:
    """``recorded_utc`` as ISO 8601 text (a TOML date-time, or a string that `datetime.fromisoformat` reads)."""
    import datetime as dt

    if isinstance(value, (dt.datetime, dt.date)):
        return value.isoformat()
    if isinstance(value, str):
        try:
            return dt.datetime.fromisoformat(value.strip()).isoformat()
        except ValueError:
            pass
    raise MeasuredDataError(f"{where}: recorded_utc must be an ISO 8601 date and time (e.g. 2026-03-01T14:05:00Z), "
                            f"got {value!r}")


def load_spec(path: str | os.PathLike) -> tuple[dict, list[dict]]:
    """Read an import spec: (``[rig]`` values, the ``[[recording]]`` tables), every key checked."""
    from ._toml import tomllib

    p = Path(path)
    if not p.is_file():
        raise MeasuredDataError(f"import spec must be an existing TOML file, got {str(p)!r}")
    try:
        obj = tomllib.loads(p.read_text(encoding="utf-8-sig"))   # a byte-order mark (Windows editors) is allowed
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise MeasuredDataError(f"{p}: not valid TOML ({exc})") from None
    extra = [k for k in obj if k not in ("rig", "recording")]
    if extra:
        raise MeasuredDataError(f"{p}: key {extra[0]!r} is not one of rig, recording")
    rig_in = obj.get("rig", {})
    if not isinstance(rig_in, dict):
        raise MeasuredDataError(f"{p}: rig must be a table ([rig])")
    rig = {}
    for k, v in rig_in.items():
        if k not in RIG_KEYS:
            raise MeasuredDataError(f"{p}: [rig] key {k!r} is not one of {', '.join(RIG_KEYS)}")
        rig[k] = _number(k, v, f"{p}: [rig]")
    recs = obj.get("recording")
    if isinstance(recs, dict):
        raise MeasuredDataError(f"{p}: recording must be an array of tables ([[recording]], double brackets), "
                                f"got a single table ([recording])")
    if not isinstance(recs, list) or not recs:
        raise MeasuredDataError(f"{p}: no [[recording]] table (one per recording to import)")
    out = []
    for i, r in enumerate(recs):
        where = f"{p}: recording {i + 1}"
        for k in r:
            if k not in RECORDING_KEYS:
                raise MeasuredDataError(f"{where}: key {k!r} is not one of {', '.join(RECORDING_KEYS)}")
        rec = dict(rig)
        for k, v in r.items():
            if k in RIG_KEYS:
                rec[k] = _number(k, v, where)
            elif k == "recorded_utc":
                rec[k] = _timestamp(v, where)
            elif not isinstance(v, str) or not v.strip():
                raise MeasuredDataError(f"{where}: {k} must be a non-empty string, got {v!r}")
            else:
                rec[k] = v.strip()
        label = rec.get("label")
        if label not in LABELS:
            raise MeasuredDataError(f"{where}: label must be one of {', '.join(LABELS)}, got {label!r}")
        if "encoders" not in rec:
            raise MeasuredDataError(f"{where}: encoders (the file with both shafts' encoder columns) is missing")
        missing = [k for k in REQUIRED if k not in rec]
        if missing:
            raise MeasuredDataError(f"{where}: {missing[0]} is missing (give it under [rig] or in the recording)")
        out.append(rec)
    return rig, out


def _params(rec: dict, duration_s: float, fs_hz: float) -> Scenario:
    """The recording's scenario (normalised here, where it enters gearte)."""
    return Scenario.from_params({
        "preset": SOURCE_PRESET, "fault": rec["label"], "speed_rpm": rec["speed_rpm"],
        "load_Nm": rec["load_Nm"], "duration_s": round(duration_s, 6), "seed": rec.get("seed", 0),
        "step_s": 1.0 / fs_hz,
        "encoder_ppr": max(rec["encoder_counts_per_rev"] // sensors.QUADRATURE, 1),
        **{k: rec[k] for k in ds.SPECIMEN_PARAMS if k in rec and k not in ds.SIMULATOR_PARAMS}})


def _recording(rec: dict, base: Path, where: str) -> tuple[dict, dict[str, np.ndarray], dict]:
    """(params, arrays, meta extras) of one recording, everything checked."""
    enc_path = (base / rec["encoders"]).resolve()
    enc_cols = read_columns(enc_path, ENCODER_COLUMNS)
    accel = None
    a_start = 0.0
    if "accelerometer" in rec:
        acc_path = (base / rec["accelerometer"]).resolve()
        acc_cols = read_columns(acc_path, ACCEL_COLUMNS)
        accel = (acc_path, *_accelerometer(acc_cols, rec, str(acc_path)))
        a_start = _accel_start(rec, acc_cols, enc_cols, accel[2], str(acc_path))
    enc = _encoders(enc_cols, rec, str(enc_path), None if accel is None else (a_start, accel[2]))
    n = enc.arrays["encoder_in_counts"].size
    arrays = {"time_s": np.arange(n) / enc.fs_hz, **enc.arrays}
    units = {k: ds.UNITS[k] for k in arrays}
    sources = {"encoders": {"file": enc_path.name, "sha256": ds.sha256_file(enc_path), "kind": enc.source}}
    extra: dict[str, Any] = {}
    if accel is not None:
        acc_path, a, fa = accel
        k0 = int(math.ceil((enc.t0_s - a_start) * fa - 1e-6))    # first accelerometer sample at/after time zero
        offset = a_start + k0 / fa - enc.t0_s
        if k0 < 0:
            raise MeasuredDataError(f"{acc_path}: the accelerometer starts {a_start - enc.t0_s:.6g} s after the "
                                    f"encoder record (at {a_start:.9g} s, the encoder record at {enc.t0_s:.9g} s); "
                                    f"it must start at or before it")
        a = a[k0:]
        n_a = min(a.size, int(math.floor((n / enc.fs_hz) * fa)))
        if n_a < MIN_SAMPLES:
            raise MeasuredDataError(f"{acc_path}: only {n_a} accelerometer samples overlap the encoder record")
        a = a[:n_a]
        sens = rec.get("accel_sensitivity_V_per_m_per_s2")
        arrays.update({"accel_time_s": np.arange(n_a) / fa, "accel_m_per_s2": a})
        if sens is not None:       # the sensor's voltage only where its sensitivity is known
            arrays["accel_V"] = a * float(sens)
        units.update({k: ds.UNITS[k] for k in ds.ACCEL_CHANNELS if k in arrays})
        sources["accelerometer"] = {"file": acc_path.name, "sha256": ds.sha256_file(acc_path)}
        extra["accel_offset_s"] = float(offset)
        extra["accelerometer"] = {"measures": "measured",
                                  "sensitivity_V_per_m_per_s2": None if sens is None else float(sens),
                                  "range_m_per_s2": rec.get("accel_range_m_per_s2")}
        if rec.get("accel_range_m_per_s2") is not None:
            r = float(rec["accel_range_m_per_s2"])
            extra["channel_range"] = {"accel_m_per_s2": [-r, r]}      # the stated full scale, as the rails
            extra["clipped_fraction"] = {"accel_m_per_s2": sensors.clipped_fraction(a, -r, r)}   # not accel_V
    params = _params(rec, n / enc.fs_hz, enc.fs_hz)
    extra.setdefault("clipped_fraction", None)
    if accel is not None:
        extra["accel_fs_hz"] = accel[2]
    if rec.get("recorded_utc"):
        extra["recorded_utc"] = rec["recorded_utc"]
    extra["encoder_zero"] = {s: next((k for k in keys if rec.get(k) is not None), None)
                             for s, keys in ENCODER_ZERO_KEYS.items()}
    extra.update({"fs_hz": enc.fs_hz, "z1": rec["z1"], "z2": rec["z2"], "units": units,
                  "encoder_counts_per_rev": rec["encoder_counts_per_rev"],
                  "te_sign": "TE = theta_in*z1/z2 - theta_out (> 0: output lags)",
                  "source": "measured", "recording_id": rec.get("id"), "source_files": sources,
                  "record_start_s": enc.t0_s})
    return params, arrays, extra


def _check_baselines(spec: Path, built: list[tuple[dict, dict, dict, dict]]) -> dict[str, str]:
    """Recording id -> dataset id, after checking that ids are unique and that every ``baseline_of``
    names another recording, labelled healthy, of the same pinion, gear and mounting."""
    by_id: dict[str, tuple[dict, dict]] = {}
    for i, (rec, params, _, _) in enumerate(built):
        rid = rec.get("id")
        if rid is None:
            continue
        if rid in by_id:
            raise MeasuredDataError(f"{spec}: recording {i + 1}: id {rid!r} is already the id of recording "
                                    f"{by_id[rid][2] + 1} (ids must be unique)")
        by_id[rid] = (rec, params, i)
    for i, (rec, params, _, _) in enumerate(built):
        baseline = rec.get("baseline_of")
        if baseline is None:
            continue
        where = f"{spec}: recording {i + 1}" + (f" ({rec['id']})" if rec.get("id") else "")
        if baseline not in by_id:
            raise MeasuredDataError(f"{where}: baseline_of {baseline!r} names no recording id of this spec")
        if baseline == rec.get("id"):
            raise MeasuredDataError(f"{where}: baseline_of {baseline!r} names the recording itself (a baseline is "
                                    f"another, earlier recording of the same gears)")
        b_rec, b_params, _ = by_id[baseline]
        if b_rec["label"] != "healthy":
            raise MeasuredDataError(f"{where}: baseline_of {baseline!r} is labelled {b_rec['label']!r}; a baseline "
                                    f"must be labelled 'healthy'")
        for k in ("pinion_specimen", "gear_specimen", "mounting"):
            if params.get(k) != b_params.get(k):
                raise MeasuredDataError(f"{where}: {k} = {params.get(k)} but its baseline_of {baseline!r} has "
                                        f"{k} = {b_params.get(k)} (a baseline is of the same gears and mounting)")
    return {rid: ds.scenario_id(p) for rid, (_, p, _) in by_id.items()}


def import_recordings(spec_path: str | os.PathLike, out_dir: str | os.PathLike) -> dict[str, Any]:
    """Import the recordings an import spec names into a new dataset folder `out_dir`.

    Every file and value is checked before anything is written; the dataset is written into a
    temporary folder beside `out_dir` and renamed into place, so a failure leaves no `out_dir`.
    Data files are found relative to the spec's folder. Returns the manifest written.

    Raises
    ------
    MeasuredDataError
        A bad spec, file, column or value (one line naming it), or an `out_dir` that exists.
    """
    spec = Path(spec_path)
    out = check_output_dir(out_dir, "--out")
    if out.exists():
        raise MeasuredDataError(f"--out {str(out)!r} exists: give a new folder (an import never merges into "
                                f"or overwrites a dataset)")
    _, recs = load_spec(spec)
    base = spec.resolve().parent
    built = []
    ids: dict[str, str] = {}
    for i, rec in enumerate(recs):
        where = f"{spec}: recording {i + 1}" + (f" ({rec['id']})" if rec.get("id") else "")
        params, arrays, extra = _recording(rec, base, where)
        sid = params.id
        if sid in ids:
            raise MeasuredDataError(f"{where}: same label, speed, load, seed, specimens and mounting as {ids[sid]} "
                                    f"(scenario {sid}): give the repeat a different seed")
        ids[sid] = where
        built.append((rec, params, arrays, extra))
    by_recording_id = _check_baselines(spec, built)
    manifest = ds.new_manifest(source="measured", import_spec_sha256=ds.sha256_file(spec))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.import-", dir=out.parent))
    try:
        for rec, params, arrays, extra in built:
            baseline = rec.get("baseline_of")
            entry_extra = {"baseline_id": by_recording_id[baseline]} if baseline else {}
            if baseline:     # as a batch's baseline_seeds does: params name the baseline scenario too
                params = dataclasses.replace(params, baseline_of=by_recording_id[baseline])
            meta = ds.scenario_meta(params, **{**extra, **entry_extra})
            sid = params.id
            sha = ds.write_scenario_bytes(tmp / ds.scenario_relpath(sid), ds.encode_scenario(arrays, meta))
            manifest["scenarios"].append(ds.scenario_entry(params, status="done", sha256=sha,
                                                           recording_id=rec.get("id"), **entry_extra))
        ds.write_manifest(tmp, manifest)
        os.chmod(tmp, 0o777 & ~ds._umask())    # mkdtemp makes 0700; a new folder gets what the umask gives
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest


# ---------------------------------------------------------------------------------------------------
# the twin's recordings as a rig's files (to try the import, and everything after it, on known content)


def twin_edge_times(theta_rad, time_s, counts_per_rev: int, offset_counts: float = 0.0,
                    mounting: sensors.EncoderMounting | None = None) -> tuple[np.ndarray, int]:
    """Edge time-stamps (s) of a twin encoder, and the count of the first one from the shaft's zero.

    The encoder disc's angle in counts, ``x = disc(theta) counts_per_rev / 2 pi + offset_counts``
    (`cosim.sensors.encoder_timed_angle_rad`'s model), linear between samples; edge k is where x
    crosses the integer k. The time-interval angle the import makes of them is then x itself at every
    sample, the twin's ``te_timed_rad`` up to the grating's constant sub-count offset and the counter
    clock's quantisation. Needs a shaft that turns one way (x increasing)."""
    th = np.asarray(theta_rad, dtype=float)
    t = np.asarray(time_s, dtype=float)
    disc = (mounting or sensors.PERFECT_ENCODER).disc_angle_rad(th)
    x = disc * (int(counts_per_rev) / (2.0 * np.pi)) + float(offset_counts)
    if np.any(np.diff(x) <= 0):
        raise ValueError("theta_rad must increase strictly (a shaft that turns one way) to give edge time-stamps")
    k = np.arange(math.ceil(x[0]), math.floor(x[-1]) + 1)
    return np.interp(k, x, t), int(k[0])


def _csv_columns_text(columns: dict[str, np.ndarray]) -> str:
    """A CSV of `columns`, each value ``%.17g`` (read back to the same double); a shorter column ends
    in empty cells."""
    n = max(len(v) for v in columns.values())
    cols = [list(map("{:.17g}".format, np.asarray(a, dtype=float).tolist())) + [""] * (n - len(a))
            for a in columns.values()]
    return ",".join(columns) + "\n" + "\n".join(map(",".join, zip(*cols))) + "\n"


def export_twin_recording(scenario: ds.Recording, folder: str | os.PathLike, stem: str,
                          zero: bool = True) -> dict[str, Any]:
    """Write a twin recording as a rig's files: ``<stem>_edges.csv`` (both encoders' edge time-stamps)
    and ``<stem>_accel.csv`` (``accel_time_s``, ``accel_m_per_s2``), and return its ``[[recording]]``
    table for an import spec (with each encoder's ``first_count`` when `zero`, so the import counts the
    angle from the twin's zero). Needs the recording's true shaft angles (``theta_in_rad``,
    ``theta_out_rad``) and its meta's encoder offsets and mountings."""
    a, meta = scenario.arrays, scenario.meta
    p = meta["params"]
    cpr = int(meta["encoder_counts_per_rev"])
    mnt = meta.get("encoder_mounting") or {}
    off = meta.get("encoder_offset_counts") or {"in": 0.0, "out": 0.0}
    folder = Path(folder)
    edges, first = {}, {}
    for s, ch in (("in", "theta_in_rad"), ("out", "theta_out_rad")):
        m = sensors.EncoderMounting(**mnt[s]) if mnt.get(s) else None
        edges[f"encoder_{s}_edge_s"], first[s] = twin_edge_times(a[ch], a["time_s"], cpr, off[s], m)
    enc = folder / f"{stem}_edges.csv"
    ds.atomic_write_bytes(enc, _csv_columns_text(edges).encode())
    rec: dict[str, Any] = {"id": stem, "label": p["fault_class"], "seed": int(p["seed"]),
                           "speed_rpm": float(p["speed_rpm"]), "load_Nm": float(p["load_Nm"]),
                           **{k: int(p[k]) for k in ("pinion_specimen", "gear_specimen", "mounting")},
                           "encoders": enc.name}
    if zero:
        rec.update({f"encoder_{s}_first_count": first[s] for s in first})
    if "accel_m_per_s2" in a:
        acc = folder / f"{stem}_accel.csv"
        ds.atomic_write_bytes(acc, _csv_columns_text({"accel_time_s": a["accel_time_s"],
                                                      "accel_m_per_s2": a["accel_m_per_s2"]}).encode())
        rec["accelerometer"] = acc.name
    return rec


def write_spec(path: str | os.PathLike, rig: dict[str, Any], recordings: list[dict[str, Any]]) -> Path:
    """Write an import spec (TOML) of ``[rig]`` values and ``[[recording]]`` tables (numbers and strings)."""
    def val(v):
        return json.dumps(v) if isinstance(v, str) else repr(v) if isinstance(v, float) else str(int(v))

    lines = ["[rig]", *(f"{k} = {val(v)}" for k, v in rig.items())]
    for r in recordings:
        lines += ["", "[[recording]]", *(f"{k} = {val(v)}" for k, v in r.items())]
    path = Path(path)
    ds.atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())
    return path


__all__ = ["MeasuredDataError", "LABELS", "RIG_KEYS", "RECORDING_KEYS", "ENCODER_COLUMNS", "ACCEL_COLUMNS",
           "read_columns", "counts_from_edges", "timed_counts_from_edges", "load_spec", "import_recordings",
           "ENCODER_ZERO_KEYS", "twin_edge_times", "export_twin_recording", "write_spec"]
