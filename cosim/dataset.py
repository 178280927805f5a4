"""Dataset I/O: one `.npz` per scenario plus `manifest.json` (the format is `docs/dataset.md`).

Numpy and the standard library only (no pickles, no FMI), so the classifier and anyone else can read
a dataset with this module or with plain ``np.load(path, allow_pickle=False)``.

Writing is atomic: every file is written to a temporary name in the same folder, flushed and
fsync'ed, then renamed over the final name with `os.replace`, so a reader (or a resumed batch) sees
either the previous complete file or the new complete file, never a partial one; the file gets the
permissions the user's umask gives a new file (0644 under the usual 022). Scenario files are
written byte-for-byte reproducibly (fixed zip timestamps), so the same data gives the same sha256.

Reading is verified: every reader of a dataset (this module's `iter_scenarios`/`load_dataset`, the
classifier through `read_entry`/`entry_channels`/`entry_meta`) checks each file's sha256 against the
manifest in one place, `verify_file`, and a mismatch is a DatasetError naming the file. A file is
hashed once per process while its size and modification time stay the same.

Example
-------
>>> import numpy as np, tempfile, pathlib
>>> from cosim import dataset
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> params = dataset.normalise_params({"preset": "rig", "fault": "crack", "speed_rpm": 600,
...                                    "load_Nm": 0, "duration_s": 0.1, "seed": 0})
>>> sid = dataset.scenario_id(params)
>>> sha = dataset.write_scenario(d / dataset.scenario_relpath(sid),
...                              {"time_s": np.arange(3) / 1e4, "te_m": np.zeros(3)},
...                              dataset.scenario_meta(params))
>>> dataset.read_scenario(d / dataset.scenario_relpath(sid)).meta["params"]["fault_class"]
'crack'
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import re
import tempfile
import threading
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

SCHEMA = "gearte-dataset"
SCHEMA_VERSION = 1
MANIFEST_NAME = "manifest.json"
SCENARIO_DIR = "scenarios"
STATUSES = ("done", "failed", "pending")
FAULT_CLASSES = ("healthy", "crack", "pitting", "broken", "double-crack")
"""The paper's five classes (labels are the fault word before ':' or '@')."""

DEFAULT_SETTLE_S = 0.2
DEFAULT_STEP_S = 1e-4
DEFAULT_ENCODER_PPR = 10_000
DEFAULT_ASSEMBLY_RUNOUT_UM = 0.0
DEFAULT_DRIVE_RIPPLE = True
"""Servo and brake torque ripple on (their physics modules' defaults); false: an ideal drive and load."""
DEFAULT_ENCODER_ERRORS = True
"""Encoder mounting errors (disc eccentricity, coupling misalignment) drawn from `mounting`."""
DEFAULT_RUN_SCATTER = True
"""Run-to-run scatter on (`cosim.scatter.RunScatter.rig`, drawn from the seed); false: none, the
results before it existed."""
SPECIMEN_PARAMS: dict[str, int] = {"accuracy_grade": 0, "pinion_specimen": 0, "gear_specimen": 0,
                                   "mounting": 0}
"""GearPair parameters of these exact names (docs/fmu.md) and their defaults: ISO 1328-1 grade (0 =
perfect geometry), the physical pinion, the physical gear, the assembly (also the encoders')."""
RELIEF_PARAMS: dict[str, Any] = {"tip_relief_um": 0.0, "tip_relief_length_mm": 0.0, "tip_relief_shape": "linear"}
"""Grid keys of the tip relief of both gears (docs/batch.md) and their defaults: amount in µm (0 = the
preset's, unmodified), roll length in mm (0 = long relief), shape (`gearte_physics.tip_relief`). In a
scenario's params (`normalise_params`) only with a relief amount, and then those that differ from
these; its id (`scenario_id`) then ends in ``-tr2um``, ``-trl1.2mm``, ``-parabolic`` (before any
``-drag``)."""

# FMU output name -> (dataset channel name, unit). The one place this mapping lives.
RIG_CHANNELS: dict[str, tuple[str, str]] = {
    "time_s": ("time_s", "s"),
    "TE": ("te_m", "m"),
    "DTE": ("dte_m", "m"),
    "TE_angle": ("te_angle_rad", "rad"),
    "theta_in": ("theta_in_rad", "rad"),
    "theta_out": ("theta_out_rad", "rad"),
    "omega_in": ("omega_in_rad_per_s", "rad/s"),
    "omega_out": ("omega_out_rad_per_s", "rad/s"),
    "x_p": ("x_p_m", "m"),
    "y_p": ("y_p_m", "m"),
    "x_g": ("x_g_m", "m"),
    "y_g": ("y_g_m", "m"),
    "ax_p": ("ax_p_m_per_s2", "m/s2"),
    "ay_p": ("ay_p_m_per_s2", "m/s2"),
    "ax_g": ("ax_g_m_per_s2", "m/s2"),
    "ay_g": ("ay_g_m_per_s2", "m/s2"),
    "k_mesh": ("k_mesh_N_per_m", "N/m"),
    "F_mesh": ("F_mesh_N", "N"),
    "a_housing": ("a_housing", "m/s2"),
    # GearPair outputs that older FMUs lack (docs/fmu.md), recorded when the FMU has them
    "contact": ("contact", "1"),
    "theta_p": ("theta_p_rad", "rad"),
    "theta_g": ("theta_g_rad", "rad"),
    "omega_p": ("omega_p_rad_per_s", "rad/s"),
    "omega_g": ("omega_g_rad_per_s", "rad/s"),
    "F_bx_p": ("F_bx_p_N", "N"),
    "F_by_p": ("F_by_p_N", "N"),
    "F_bx_g": ("F_bx_g_N", "N"),
    "F_by_g": ("F_by_g_N", "N"),
    "tau_in": ("tau_in_Nm", "N.m"),
    "tau_load": ("tau_load_Nm", "N.m"),
}
SENSOR_CHANNELS: dict[str, str] = {
    "encoder_in_counts": "count",
    "encoder_out_counts": "count",
    "te_count_rad": "rad",
    "te_timed_rad": "rad",
    "accel_time_s": "s",
    "accel_V": "V",
    "accel_m_per_s2": "m/s2",
}
UNITS: dict[str, str] = {**{c: u for c, u in RIG_CHANNELS.values()}, **SENSOR_CHANNELS}
"""Unit of every channel a scenario file may hold."""
ENCODER_CHANNELS = ("encoder_in_counts", "encoder_out_counts", "te_count_rad", "te_timed_rad")
"""The encoders' channels (`cosim.sensors.encoders`), on the `time_s` time base: counts, the paper's
count TE and the time-interval TE, both TE = theta_in Z1/Z2 - theta_out (datasets of earlier versions
had the TE channels `te_encoder_rad` / `te_encoder_timed_rad`, with the opposite sign)."""
ACCEL_CHANNELS = ("accel_time_s", "accel_V", "accel_m_per_s2")
"""Channels on the accelerometer's time base (`accel_fs_hz`); all others are on `time_s` (`fs_hz`)."""

MEASURED_PRESET = "measured"
"""The ``preset`` of a recording imported from a real rig (`cosim.measured`): it names no twin preset."""
SIMULATOR_PARAMS = ("settle_s", "assembly_runout_um", "encoder_errors", "drive_ripple", "run_scatter",
                    "residual_drag_Nm", "accuracy_grade")
"""Parameters that only the twin's simulation has: a measured recording's params carry none of them
(its gears' grade, its drive and its scatter are the rig's, unknown to gearte)."""
SOURCES = ("twin", "measured")
"""`meta_json.source` of a recording: simulated by the twin, or imported from a real rig."""

PARAM_KEYS = ("preset", "fault", "fault_class", "severity_pct", "speed_rpm", "load_Nm",
              "duration_s", "seed", "settle_s", "step_s", "encoder_ppr", "assembly_runout_um",
              "encoder_errors", "drive_ripple", "run_scatter", "residual_drag_Nm", *SPECIMEN_PARAMS)


class DatasetError(ValueError):
    """A dataset, manifest or scenario file that does not match the format (docs/dataset.md)."""


class FolderTakenError(ValueError):
    """`write_new_folder`'s refusal of an output folder that another process filled (or made a file) while
    the command ran: nothing was written there, and the result is still in memory (it may go elsewhere)."""


# ---------------------------------------------------------------------------------------------------
# scenario parameters and ids


def fault_is_json(fault) -> bool:
    """Whether a fault text is the JSON object form (docs/faults.md), which only the pythonfmu
    GearPair parses (the native one takes the grammar and the class form)."""
    return str(fault).strip().startswith("{")


def fault_class(fault: str) -> str:
    """The label of a fault text: the word before ':' or '@' ("crack:30@3" -> "crack").

    A JSON object text (docs/faults.md) gives its "label" entry, "custom" without one.
    """
    f = str(fault).strip()
    if fault_is_json(f):
        try:
            obj = json.loads(f)
        except json.JSONDecodeError as exc:
            raise ValueError(f"fault must be a fault word or a JSON object text, got {fault!r}") from exc
        label = obj.get("label") if isinstance(obj, dict) else None
        return str(label).strip() if label else "custom"
    return re.split(r"[:@]", f, maxsplit=1)[0].strip().lower()


def fault_severity_pct(fault: str) -> float | None:
    """The number after ':' in a fault text ("crack:30@3" -> 30.0), None when absent."""
    f = str(fault).strip()
    if fault_is_json(f) or ":" not in f:
        return None
    text = f.split(":", 1)[1].split("@", 1)[0].strip()
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"fault severity must be a number after ':', got {fault!r}") from None


def normalise_params(params: dict[str, Any]) -> dict[str, Any]:
    """Canonical scenario parameters (the manifest's `params`): types fixed, label and severity added.

    Required keys: preset, fault, speed_rpm, load_Nm, duration_s, seed; optional settle_s (0.2 s),
    step_s (1e-4 s), encoder_ppr (10,000 pulses/rev; counts/rev = 4 x encoder_ppr), assembly_runout_um
    (0: none; see `cosim.batch.assembly_runout`), encoder_errors (True), drive_ripple (True),
    run_scatter (True: run-to-run scatter, `cosim.scatter`),
    residual_drag_Nm (the rig's
    `cosim.ssp.RIG_RESIDUAL_DRAG_NM`), and the specimen keys `SPECIMEN_PARAMS` (0); `scatter` (the
    grid's ``[scatter]`` magnitudes, field -> value) and `housing` (its ``[housing]`` table) only when
    given; `baseline_of`
    (the id of the scenario's healthy baseline, grid key ``baseline_seeds``) only when given. Does
    not check physical validity (the batch's grid validation does). A measured recording (preset
    `MEASURED_PRESET`) carries none of `SIMULATOR_PARAMS`. The same as
    ``cosim.scenario.Scenario.from_params(params).params()``: code that keeps the scenario uses that
    value (`Scenario`) and normalises once.
    """
    from cosim.scenario import Scenario   # the one normalisation (cosim.scenario imports this module)

    return Scenario.from_params(params).params()


def default_residual_drag_Nm() -> float:
    """The rig's assumed drag at zero brake excitation (`cosim.ssp.RIG_RESIDUAL_DRAG_NM`, N·m)."""
    from cosim.ssp import RIG_RESIDUAL_DRAG_NM  # standard library only

    return float(RIG_RESIDUAL_DRAG_NM)


def _num(x: float) -> str:
    s = f"{x:g}"
    return s.replace("+", "")


def scenario_id(params: dict[str, Any]) -> str:
    """File-name-safe scenario id, e.g. ``rig-crack30-600rpm-10Nm-2s-seed0``.

    Settle and step times are not in the id (a grid has one value for each); faults that need
    more than a word and a severity (a tooth index '@3', JSON text) get a short hash suffix.
    Specimen keys and the residual drag add a suffix only when they differ from their defaults:
    ``-g7`` (accuracy_grade), ``-p3`` (pinion_specimen), ``-w2`` (gear_specimen, the wheel),
    ``-m5`` (mounting), ``-drag0.1Nm``; the grid's ``[scatter]`` magnitudes, when given, a hash
    suffix ``-sc<8 hex>``; its ``[housing]`` table, when given, ``-hs<8 hex>``.
    """
    p = params
    fault = str(p["fault"]).strip()
    word, sev = fault_class(fault), fault_severity_pct(fault)
    slug = re.sub(r"[^a-z0-9.-]+", "_", word)
    if sev is not None:
        slug += _num(sev)
    simple = re.fullmatch(r"[A-Za-z-]+(:[0-9.]+)?", fault) is not None
    if not simple:
        slug += "-" + hashlib.sha256(fault.encode()).hexdigest()[:8]
    preset = re.sub(r"[^A-Za-z0-9.-]+", "_", str(p["preset"]))
    sid = (f"{preset}-{slug}-{_num(float(p['speed_rpm']))}rpm-{_num(float(p['load_Nm']))}Nm-"
           f"{_num(float(p['duration_s']))}s-seed{int(p['seed'])}")
    for key, tag in (("accuracy_grade", "g"), ("pinion_specimen", "p"), ("gear_specimen", "w"),
                     ("mounting", "m")):
        v = int(p.get(key, SPECIMEN_PARAMS[key]))
        if v != SPECIMEN_PARAMS[key]:
            sid += f"-{tag}{v}"
    for key, tag, unit in (("tip_relief_um", "tr", "um"), ("tip_relief_length_mm", "trl", "mm")):
        v = p.get(key, RELIEF_PARAMS[key])
        if float(v) != RELIEF_PARAMS[key]:
            sid += f"-{tag}{_num(float(v))}{unit}"
    if p.get("tip_relief_shape", RELIEF_PARAMS["tip_relief_shape"]) != RELIEF_PARAMS["tip_relief_shape"]:
        sid += f"-{re.sub(r'[^a-z0-9]+', '_', str(p['tip_relief_shape']))}"
    drag = p.get("residual_drag_Nm")
    if drag is not None and float(drag) != default_residual_drag_Nm():
        sid += f"-drag{_num(float(drag))}Nm"
    if p.get("scatter"):
        text = json.dumps({k: float(v) for k, v in sorted(dict(p["scatter"]).items())}, sort_keys=True)
        sid += "-sc" + hashlib.sha256(text.encode()).hexdigest()[:8]
    if p.get("housing"):
        text = json.dumps(dict(p["housing"]), sort_keys=True)
        sid += "-hs" + hashlib.sha256(text.encode()).hexdigest()[:8]
    return sid


def scenario_relpath(sid: str) -> str:
    """Path of a scenario's file relative to the dataset folder: ``scenarios/<id>.npz``."""
    return f"{SCENARIO_DIR}/{sid}.npz"


def scenario_meta(params: dict[str, Any], *, fs_hz: float | None = None,
                  accel_fs_hz: float | None = None, z1: int = 50, z2: int = 150,
                  fmu_guids: dict[str, str] | None = None, units: dict[str, str] | None = None,
                  **extra: Any) -> dict[str, Any]:
    """The `meta_json` object stored in every scenario file.

    ``source`` is ``"measured"`` for a measured recording (preset `MEASURED_PRESET`), else ``"twin"``;
    a measured one has no ``fmu_guids`` and an ``accel_fs_hz`` only when given (no accelerometer: none),
    a twin one the accelerometer card's 10.24 kHz by default. `params` is a `cosim.scenario.Scenario`
    (a dict is normalised first)."""
    from cosim.scenario import Scenario

    p = Scenario.of(params).params()
    measured = p["preset"] == MEASURED_PRESET
    meta = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "source": "measured" if measured else "twin",
        "params": p,
        "fs_hz": float(fs_hz) if fs_hz is not None else 1.0 / p["step_s"],
        "units": dict(units) if units is not None else {},
        "z1": int(z1),
        "z2": int(z2),
    }
    if accel_fs_hz is not None or not measured:
        meta["accel_fs_hz"] = float(10_240.0 if accel_fs_hz is None else accel_fs_hz)
    if not measured:
        meta["fmu_guids"] = dict(fmu_guids or {})
    meta.update(extra)
    return meta


# ---------------------------------------------------------------------------------------------------
# atomic file writing and checksums


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            b = f.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def _umask() -> int:
    with _UMASK_LOCK:
        mask = os.umask(0)
        os.umask(mask)
    return mask


_UMASK_LOCK = threading.Lock()


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


TMP_MARK = ".tmp-"
"""Temporary files are named ``.<final name>.tmp-<random>`` in the final file's folder."""


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` atomically: temporary file in the same folder, fsync, os.replace.

    A symlink is followed (its target is replaced, the link kept); an existing special file (a
    device such as ``/dev/stdout`` or ``/dev/null``, a FIFO) is written through, never replaced by a
    regular file (an OSError, e.g. ENOSPC from ``/dev/full``, propagates)."""
    path = Path(path)
    if path.is_symlink():
        path = Path(os.path.realpath(path))
    if path.exists() and not path.is_file() and not path.is_dir():
        try:
            with open(path, "wb") as f:
                f.write(data)
                f.flush()
        except OSError as exc:   # name the file (a failed write carries no file name)
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}{TMP_MARK}", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            if hasattr(os, "fchmod"):  # mkstemp makes 0600; a new file gets what the umask gives
                os.fchmod(f.fileno(), 0o666 & ~_umask())
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)



def write_new_folder(out: str | os.PathLike, files: dict[str, bytes], option: str = "--out", *,
                     before_rename=None, error: type[ValueError] = FolderTakenError) -> Path:
    """Write `files` ({file name: bytes}) as the folder `out`, all or nothing, never over another result:
    into a temporary folder beside it (``.<name>.tmp-<random>``), renamed into place only while `out` is
    still absent or empty (a symbolic link to an empty folder: into that folder). When another process
    filled `out` meanwhile (or put a file there), `error` (a ValueError) names `option` and the temporary
    folder is removed: nothing is written.
    `before_rename` (no arguments) runs just before the rename (a Ctrl-C checkpoint)."""
    import errno
    import shutil

    from cosim.outpaths import not_empty_message

    given = out = Path(out)
    if out.is_symlink() and out.is_dir():   # a link to an (empty) folder: the result goes into that folder
        out = out.resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}{TMP_MARK}", dir=out.absolute().parent))
    try:
        for name, data in files.items():
            atomic_write_bytes(tmp / name, data)
        os.chmod(tmp, 0o777 & ~_umask())
        if before_rename is not None:
            before_rename()
        try:
            if out.is_dir() and not out.is_symlink():
                out.rmdir()                  # empty (else ENOTEMPTY: filled meanwhile)
            os.replace(tmp, out)
        except OSError as exc:
            meanwhile = "; it was filled while this command ran, and nothing was written"
            if exc.errno in (errno.ENOTEMPTY, errno.EEXIST):
                raise error(not_empty_message(option, out) + meanwhile) from None
            if exc.errno == errno.ENOTDIR:
                raise error(f"{option} {str(out)!r} exists and is not a folder{meanwhile}") from None
            raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _fsync_dir(out.absolute().parent)
    return given


def remove_stale_tmp(folder: str | os.PathLike) -> list[Path]:
    """Delete temporary files left by an interrupted writer in `folder`; returns what was removed."""
    folder = Path(folder)
    removed = []
    if folder.is_dir():
        for p in folder.iterdir():
            if p.name.startswith(".") and TMP_MARK in p.name:
                with contextlib.suppress(OSError):
                    p.unlink()
                    removed.append(p)
    return removed


_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def encode_scenario(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> bytes:
    """The bytes of a scenario `.npz` (uncompressed zip of `.npy` members plus `meta_json`).

    Deterministic: same arrays and meta give the same bytes (members sorted, fixed timestamps).
    """
    if "meta_json" in arrays:
        raise ValueError("arrays must not contain 'meta_json' (it is written from meta)")
    members = {k: np.asarray(v) for k, v in arrays.items()}
    for k, v in members.items():
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", k):
            raise ValueError(f"array names must be identifiers, got {k!r}")
        if v.dtype == object:
            raise ValueError(f"array {k!r} must not be an object array")
    members["meta_json"] = np.array(json.dumps(meta, sort_keys=True, allow_nan=False))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name in sorted(members):
            info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, members[name], allow_pickle=False)
    return buf.getvalue()


def write_scenario(path: str | os.PathLike, arrays: dict[str, np.ndarray],
                   meta: dict[str, Any]) -> str:
    """Write one scenario file atomically; returns its sha256 (hex)."""
    data = encode_scenario(arrays, meta)
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


def write_scenario_bytes(path: str | os.PathLike, data: bytes) -> str:
    """Write already encoded scenario bytes (`encode_scenario`) atomically; returns their sha256."""
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


# ---------------------------------------------------------------------------------------------------
# reading


@dataclass
class Recording:
    """One scenario file read back: its arrays (channel name -> array) and its meta object (the
    scenario itself, before it runs, is `cosim.scenario.Scenario`)."""

    arrays: dict[str, np.ndarray]
    meta: dict[str, Any]
    path: Path | None = None

    @property
    def params(self) -> dict[str, Any]:
        return self.meta["params"]

    @property
    def label(self) -> str:
        """The class label (`params.fault_class`)."""
        return self.meta["params"]["fault_class"]

    @property
    def fs_hz(self) -> float:
        return float(self.meta["fs_hz"])

    @property
    def accel_fs_hz(self) -> float:
        return float(self.meta["accel_fs_hz"])

    def __getitem__(self, channel: str) -> np.ndarray:
        try:
            return self.arrays[channel]
        except KeyError:
            raise DatasetError(f"channel must be one of {sorted(self.arrays)}, got {channel!r}") from None


def check_schema(obj: dict[str, Any], where: str) -> None:
    """Raise DatasetError unless `obj` declares this schema and version."""
    if not isinstance(obj, dict):
        raise DatasetError(f"{where}: expected a JSON object")
    schema = obj.get("schema", SCHEMA)
    if schema != SCHEMA:
        raise DatasetError(f"{where}: schema must be {SCHEMA!r}, got {schema!r}")
    version = obj.get("schema_version")
    if version != SCHEMA_VERSION:
        raise DatasetError(f"{where}: schema_version must be {SCHEMA_VERSION}, got {version!r} "
                           f"(this reader knows version {SCHEMA_VERSION} only)")


def read_scenario(path: str | os.PathLike, channels: list[str] | tuple[str, ...] | None = None,
                  sha256: str | None = None) -> Recording:
    """Read one scenario file (no pickles).

    Parameters
    ----------
    path : path of the `.npz`.
    channels : names to load (default: all). A missing one is a DatasetError naming what exists.
    sha256 : expected checksum; a mismatch is a DatasetError.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"scenario file {path} does not exist")
    if sha256 is not None:  # "" (no checksum recorded) is refused by verify_file
        verify_file(path, sha256)
    try:
        with np.load(path, allow_pickle=False) as z:
            names = set(z.files)
            if "meta_json" not in names:
                raise DatasetError(f"{path}: no meta_json array (not a gearte scenario file)")
            meta = json.loads(str(z["meta_json"].reshape(-1)[0]))
            check_schema(meta, str(path))
            want = sorted(names - {"meta_json"}) if channels is None else list(channels)
            missing = [c for c in want if c not in names]
            if missing:
                raise DatasetError(f"{path}: channels {missing} are missing; it has "
                                   f"{sorted(names - {'meta_json'})}")
            arrays = {c: z[c] for c in want}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, json.JSONDecodeError) as exc:
        if isinstance(exc, DatasetError):
            raise
        why = "not a zip of plain numpy arrays" if "pickle" in str(exc) else exc
        raise DatasetError(f"{path}: unreadable scenario file ({why})") from exc
    return Recording(arrays=arrays, meta=meta, path=path)


def clipped_fractions(meta: dict[str, Any]) -> dict[str, float] | None:
    """The recording's `clipped_fraction` meta entry ({channel: fraction of its samples at or beyond
    its DAQ range}), or None where none is known (a recording made before the range was modelled, or
    an import without one)."""
    cf = meta.get("clipped_fraction")
    if not isinstance(cf, dict):
        return None
    return {str(k): float(v) for k, v in cf.items() if v is not None}


def clipping_summary(metas) -> dict[str, dict[str, Any]]:
    """Per ranged channel over recordings' metas: ``{"recordings", "clipped" (recordings with any
    clipped sample), "max_fraction", "mean_fraction", "channel_range" (the channel's rails [lo, hi]
    when every recording states the same `channel_range`, else None)}``; recordings without a known
    range are counted
    under ``"unknown"`` of every channel seen (an empty dict when no recording reports one)."""
    seen: dict[str, list[float]] = {}
    rails: dict[str, set] = {}
    unknown = 0
    for meta in metas:
        cf = clipped_fractions(meta)
        if cf is None:
            unknown += 1
            continue
        cr = meta.get("channel_range") if isinstance(meta.get("channel_range"), dict) else {}
        for ch, f in cf.items():
            seen.setdefault(ch, []).append(f)
            r = cr.get(ch)
            rails.setdefault(ch, set()).add(tuple(float(x) for x in r) if isinstance(r, (list, tuple)) else None)
    return {ch: {"recordings": len(v), "clipped": int(sum(f > 0 for f in v)), "max_fraction": max(v),
                 "mean_fraction": sum(v) / len(v), "unknown": unknown,
                 "channel_range": (list(next(iter(rails[ch]))) if len(rails[ch]) == 1 and None not in rails[ch]
                                   else None)} for ch, v in seen.items()}


def dataset_clipping(dataset_dir: str | os.PathLike) -> dict[str, dict[str, Any]]:
    """`clipping_summary` of a dataset's finished recordings per fault class (and "healthy repeats":
    the healthy recordings without `baseline_of` when the dataset has baselines), from their metas
    only (no channel is read)."""
    groups: dict[str, list] = {}
    metas = [s.meta for _, s in iter_scenarios(dataset_dir, [], "done", True)]
    baselines = any(m["params"].get("baseline_of") for m in metas)
    for m in metas:
        label = m["params"]["fault_class"]
        if baselines and label == "healthy" and not m["params"].get("baseline_of"):
            label = "healthy repeats"
        groups.setdefault(label, []).append(m)
    return {k: clipping_summary(v) for k, v in groups.items()}


_VERIFIED: dict[tuple[str, int, int], str] = {}


def verify_file(path: str | os.PathLike, sha256: str | None) -> None:
    """Raise DatasetError naming the file unless its sha256 equals the manifest's `sha256`.

    The one place dataset files are checked. A file already verified in this process is not hashed
    again while its size and modification time are unchanged.
    """
    path = Path(path)
    if not sha256:
        raise DatasetError(f"scenario file {path}: the manifest records no sha256 for it, so it cannot "
                           f"be verified (rerun the batch into the dataset to redo it)")
    try:
        st = path.stat()
    except OSError:
        raise DatasetError(f"scenario file {path} listed in the manifest does not exist") from None
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if _VERIFIED.get(key) == sha256:
        return
    actual = sha256_file(path)
    if actual != sha256:
        raise DatasetError(f"scenario file {path} does not match its manifest entry (sha256 {actual[:12]}..., "
                           f"manifest {sha256[:12]}...): it changed after the batch wrote it; rerun "
                           f"`gear-cosim batch` into the dataset to redo it")
    _VERIFIED[key] = sha256


def entry_path(dataset_dir: str | os.PathLike, entry: dict[str, Any]) -> Path:
    """The file of a `done` manifest entry (DatasetError if the entry names none, or one outside the
    dataset folder: an absolute path or one with ``..``)."""
    if not entry.get("file"):
        raise DatasetError(f"manifest entry {entry.get('id')!r} of {dataset_dir} names no file")
    rel = Path(str(entry["file"]))
    if rel.is_absolute() or ".." in rel.parts:
        raise DatasetError(f"manifest entry {entry.get('id')!r} of {dataset_dir} names the file "
                           f"{entry['file']!r}, outside the dataset folder (files are {SCENARIO_DIR}/<id>.npz)")
    return Path(dataset_dir) / rel


def meta_mismatch(meta: dict[str, Any], entry_id: str, entry_params: dict[str, Any]) -> str | None:
    """How a scenario file's embedded meta differs from its manifest entry (None: it does not).

    Compared: the scenario id the file's parameters give, and every parameter present in both (the
    label ``fault_class`` among them); numbers compare as floats."""
    p = meta.get("params") if isinstance(meta, dict) else None
    if not isinstance(p, dict):
        return "no scenario parameters in its meta_json"
    problems = []
    try:
        file_id = scenario_id(p)
    except (KeyError, TypeError, ValueError):
        file_id = None
    if file_id != entry_id:
        problems.append(f"scenario {file_id!r}, manifest {entry_id!r}")
    for k in sorted(set(p) & set(entry_params)):
        a, b = p[k], entry_params[k]
        same = a == b
        if not same and isinstance(a, (int, float)) and isinstance(b, (int, float)):
            same = float(a) == float(b)
        if not same:
            problems.append(f"{k} {a!r}, manifest {b!r}")
    return "; ".join(problems) or None


def check_entry_meta(path: str | os.PathLike, meta: dict[str, Any], entry_id: str,
                     entry_params: dict[str, Any]) -> None:
    """DatasetError in one line naming the file unless its meta matches its manifest entry
    (`meta_mismatch`): a file swapped or renamed together with its sha256 line is caught here."""
    why = meta_mismatch(meta, entry_id, entry_params)
    if why:
        raise DatasetError(f"scenario file {path} does not hold the scenario its manifest entry names "
                           f"({why}): files swapped or renamed; rerun `gear-cosim batch` into the "
                           f"dataset to redo them")


def read_meta(path: str | os.PathLike) -> dict[str, Any]:
    """The meta object of a scenario file, read without hashing the file (cheap: one zip member);
    readers that use the data verify the sha256 too (`read_entry`)."""
    return read_scenario(path, channels=[]).meta


def read_entry(dataset_dir: str | os.PathLike, entry: dict[str, Any], channels=None) -> Recording:
    """The scenario file of a manifest entry, its sha256 verified (`verify_file`) and its embedded
    meta compared with the entry (`check_entry_meta`)."""
    sc = read_scenario(entry_path(dataset_dir, entry), channels, sha256=entry.get("sha256") or "")
    check_entry_meta(sc.path, sc.meta, entry["id"], entry.get("params") or {})
    return sc


def file_channels(path: str | os.PathLike, sha256: str | None) -> list[str]:
    """The channel names in a scenario file (verified against `sha256` first), without loading them."""
    path = Path(path)
    verify_file(path, sha256)
    try:
        with np.load(path, allow_pickle=False) as z:
            return [c for c in z.files if c != "meta_json"]
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise DatasetError(f"{path}: unreadable scenario file ({exc})") from exc


def file_meta(path: str | os.PathLike, sha256: str | None) -> dict[str, Any]:
    """The meta object of a scenario file (verified against `sha256` first)."""
    return read_scenario(path, channels=[], sha256=sha256 or "").meta


def entry_channels(dataset_dir: str | os.PathLike, entry: dict[str, Any]) -> list[str]:
    """The channel names in a manifest entry's file (verified first)."""
    return file_channels(entry_path(dataset_dir, entry), entry.get("sha256"))


def entry_meta(dataset_dir: str | os.PathLike, entry: dict[str, Any]) -> dict[str, Any]:
    """The meta object of a manifest entry's file (verified first, compared with the entry)."""
    path = entry_path(dataset_dir, entry)
    meta = file_meta(path, entry.get("sha256"))
    check_entry_meta(path, meta, entry["id"], entry.get("params") or {})
    return meta


def read_manifest(dataset_dir: str | os.PathLike) -> dict[str, Any]:
    """Read and check `manifest.json` of a dataset folder (schema and version)."""
    p = Path(dataset_dir) / MANIFEST_NAME
    if not p.is_file():
        raise DatasetError(f"dataset folder {dataset_dir} has no {MANIFEST_NAME}")
    try:
        manifest = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{p}: not valid JSON ({exc})") from exc
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{p}: not UTF-8 JSON text (byte {exc.start})") from None
    except OSError as exc:
        raise DatasetError(f"{p}: cannot be read ({exc.strerror or exc})") from None
    check_schema(manifest, str(p))
    if manifest.get("schema") != SCHEMA:
        raise DatasetError(f"{p}: schema must be {SCHEMA!r}, got {manifest.get('schema')!r}")
    if not isinstance(manifest.get("scenarios"), list):
        raise DatasetError(f"{p}: 'scenarios' must be a list")
    for i, e in enumerate(manifest["scenarios"]):
        why = _entry_problem(e)
        if why:
            raise DatasetError(f"{p}: scenarios[{i}] {why} (the manifest was changed by hand or damaged)")
    return manifest


def _entry_problem(e: Any) -> str | None:
    """Why a manifest entry is malformed (None if it is not): the fields every reader relies on."""
    if not isinstance(e, dict):
        return f"must be an object, got {type(e).__name__}"
    if not isinstance(e.get("id"), str) or not e["id"]:
        return f"must have a non-empty string 'id', got {e.get('id')!r}"
    if e.get("status") not in STATUSES:
        return f"({e['id']}) must have a status in {', '.join(STATUSES)}, got {e.get('status')!r}"
    if not isinstance(e.get("params"), dict):
        return f"({e['id']}) must have an object 'params', got {type(e.get('params')).__name__}"
    return None


def iter_scenarios(dataset_dir: str | os.PathLike, channels=None, status: str = "done",
                   verify: bool = True, **param_filter: Any) -> Iterator[tuple[dict, Recording]]:
    """Yield (manifest entry, Recording) for the scenarios of a dataset with the given status.

    `param_filter` keeps only entries whose params equal the given values (e.g. ``load_Nm=10.0``,
    ``fault_class="crack"``). With `verify` (the default), each file's sha256 is checked against
    the manifest (`verify_file`); a mismatch is a DatasetError naming the file.
    """
    d = Path(dataset_dir)
    manifest = read_manifest(d)
    for entry in manifest["scenarios"]:
        if entry.get("status") != status:
            continue
        if any(entry["params"].get(k) != v for k, v in param_filter.items()):
            continue
        if verify:
            yield entry, read_entry(d, entry, channels)
        else:   # no sha256, but the file must still be the entry's scenario
            sc = read_scenario(entry_path(d, entry), channels)
            check_entry_meta(sc.path, sc.meta, entry["id"], entry["params"])
            yield entry, sc


def load_dataset(dataset_dir: str | os.PathLike, channels=None, verify: bool = True,
                 **param_filter: Any) -> list[Recording]:
    """All finished scenarios of a dataset (see `iter_scenarios`)."""
    return [s for _, s in iter_scenarios(dataset_dir, channels, "done", verify, **param_filter)]


def verify_entry(dataset_dir: str | os.PathLike, entry: dict[str, Any]) -> bool:
    """True when a manifest entry is `done` and its file exists with the recorded sha256 and holds
    the entry's scenario (`meta_mismatch`: a file swapped together with its sha256 is not intact)."""
    if entry.get("status") != "done" or not entry.get("sha256") or not entry.get("file"):
        return False
    p = Path(dataset_dir) / entry["file"]
    if not (p.is_file() and sha256_file(p) == entry["sha256"]):
        return False
    try:
        return meta_mismatch(read_meta(p), entry.get("id"), entry.get("params") or {}) is None
    except DatasetError:
        return False


def verify_dataset(dataset_dir: str | os.PathLike) -> list[str]:
    """Problems of a dataset, all at once (empty list = every `done` file present and intact)."""
    d = Path(dataset_dir)
    problems = []
    try:
        manifest = read_manifest(d)
    except DatasetError as exc:
        return [str(exc)]
    for e in manifest["scenarios"]:
        if e.get("status") == "done" and not verify_entry(d, e):
            problems.append(f"{e.get('id')}: file {e.get('file')} missing, sha256 mismatch or another "
                            f"scenario's file")
    leftovers = [p.name for p in (d / SCENARIO_DIR).glob(".*") if TMP_MARK in p.name] \
        if (d / SCENARIO_DIR).is_dir() else []
    if leftovers:
        problems.append(f"temporary files left in {SCENARIO_DIR}/: {leftovers}")
    return problems


# ---------------------------------------------------------------------------------------------------
# manifest


def utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def new_manifest(fmu_guids: dict[str, str] | None = None, project_version: str | None = None,
                 **extra: Any) -> dict[str, Any]:
    """An empty manifest object."""
    if project_version is None:
        try:
            from importlib.metadata import version

            project_version = version("gearte")
        except Exception:  # not installed: fall back to the physics package's version
            from gearte_physics import __version__ as project_version
    m = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "project_version": project_version,
        "created_utc": utc_now(),
        "fmu_guids": dict(fmu_guids or {}),
        "scenarios": [],
    }
    m.update(extra)
    return m


def scenario_entry(params: dict[str, Any], status: str = "pending", sha256: str | None = None,
                   error: str | None = None, wall_s: float | None = None, **extra: Any) -> dict:
    """One manifest entry of a `cosim.scenario.Scenario` (a dict is normalised first)."""
    from cosim.scenario import Scenario

    if status not in STATUSES:
        raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
    sc = Scenario.of(params)
    p, sid = sc.params(), sc.id
    e = {"id": sid, "status": status, "params": p,
         "file": scenario_relpath(sid) if status == "done" else None,
         "sha256": sha256, "error": error, "wall_s": wall_s}
    if p.get("baseline_of"):
        e["baseline_id"] = p["baseline_of"]
    e.update(extra)
    return e


def write_manifest(dataset_dir: str | os.PathLike, manifest: dict[str, Any]) -> None:
    """Write `manifest.json` atomically (tmp + fsync + os.replace)."""
    check_schema(manifest, "manifest")

    def _clean(o):  # JSON has no NaN/inf: store them as null
        if isinstance(o, float) and not math.isfinite(o):
            return None
        if isinstance(o, dict):
            return {k: _clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [_clean(v) for v in o]
        return o

    text = json.dumps(_clean(manifest), indent=1, allow_nan=False) + "\n"
    atomic_write_bytes(Path(dataset_dir) / MANIFEST_NAME, text.encode())


__all__ = [
    "SCHEMA", "SCHEMA_VERSION", "MANIFEST_NAME", "SCENARIO_DIR", "FAULT_CLASSES", "RIG_CHANNELS",
    "MEASURED_PRESET", "SIMULATOR_PARAMS", "SOURCES",
    "SENSOR_CHANNELS", "UNITS", "ACCEL_CHANNELS", "PARAM_KEYS", "DatasetError", "Recording",
    "clipped_fractions", "clipping_summary", "dataset_clipping",
    "fault_class", "fault_severity_pct", "normalise_params", "scenario_id", "scenario_relpath",
    "scenario_meta", "sha256_file", "atomic_write_bytes", "remove_stale_tmp", "encode_scenario",
    "write_scenario", "write_scenario_bytes", "read_scenario", "read_manifest", "iter_scenarios", "load_dataset",
    "verify_entry", "verify_dataset", "verify_file", "entry_path", "read_entry", "entry_channels",
    "entry_meta", "file_channels", "file_meta", "meta_mismatch", "check_entry_meta", "read_meta",
    "new_manifest", "scenario_entry", "write_manifest",
    "check_schema",
]
