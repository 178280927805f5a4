"""Batch scenario runs exported as a dataset (docs/batch.md for the grid, docs/dataset.md for the output).

One scenario = one call of the rig (`cosim.rig.simulate_rig`, or any function with its signature)
→ the measurement chain (`cosim.sensors`: encoder counts and measured TE, accelerometer) → one
`.npz` written atomically by the parent process, and an entry in `manifest.json`.

- `load_grid(path)` / `expand_grid(obj)`: the grid is validated completely before anything runs;
  every problem is reported at once, each naming its key. Besides the operating point the grid says
  which physical gears run (`accuracy_grade`, `pinion_specimen`, `gear_specimen`, `mounting`, passed to
  GearPair under those names; ``[[specimens]]`` gives them per fault) and what "0 N·m" means
  (`residual_drag_Nm`).
- `run_batch(scenarios, out_dir, workers=N)`: parallel processes (`ProcessPoolExecutor`, spawn);
  `scheduler="tcp://host:port"`: a Dask distributed cluster. Workers return the file's bytes and the
  parent writes them, so workers need no shared file system; the batch ships the FMUs to them
  (`GearRig.ssp`'s bytes, cached on each worker by GUID), so a worker needs only
  `pip install 'gearte[cosim]'`, not the files.
  An unreachable scheduler, or one with no worker within `worker_timeout_s`, is a one-line error.
- A failed scenario (exception, or a worker process that died) is recorded with its error and never
  stops the others. The manifest is rewritten atomically after each scenario.
- Resume: rerunning keeps every scenario whose file verifies against its recorded sha256 (or, when a
  run was killed between writing a file and the manifest, whose file reads back with the same
  parameters) and reruns the missing, failed or partial ones.

Example
-------
>>> import tempfile
>>> from cosim import batch
>>> grid = batch.expand_grid({"preset": "rig", "fault": ["healthy", "crack"], "speed_rpm": 600,
...                           "load_Nm": 0, "duration_s": 0.2, "seed": 0})
>>> [s["fault_class"] for s in grid]
['healthy', 'crack']
>>> out = tempfile.mkdtemp()
>>> r = batch.run_batch(grid, out, workers=1, scenario="cosim.batch:synthetic_rig", progress=False,
...                     processes=False)
>>> r.n_done, r.n_failed
(2, 0)
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import difflib
import hashlib
import importlib
import io
import itertools
import logging
import math
import os
import signal
import sys
import threading
import time
import traceback
import xml.etree.ElementTree as ET
import zipfile
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from cosim import dataset as ds
from cosim import scatter as _scatter
from cosim import sensors
from cosim.fmus import fmu_parameter_names
from cosim.scenario import Scenario
from cosim.limits import INTEGER_LIMITS, LIMITS, integer_range_text, range_text, shown_number, within_limits

logger = logging.getLogger(__name__)

DEFAULT_SCENARIO = "cosim.rig:simulate_rig"
"""The scenario function used unless another is given ("module:function")."""

GRID_KEYS = ("preset", "fault", "speed_rpm", "load_Nm", "duration_s", "seed", "residual_drag_Nm",
             "accuracy_grade", "pinion_specimen", "gear_specimen", "mounting", *ds.RELIEF_PARAMS)
"""Keys crossed by the grid (each a value or a non-empty list of values)."""
GEAR_PARAMETER_KEYS = tuple(ds.SPECIMEN_PARAMS)
"""Grid keys passed to GearPair as parameters of the same names: accuracy_grade,
pinion_specimen, gear_specimen, mounting. `mounting` also draws the encoders' mounting errors."""
SPECIMEN_KEYS = ("pinion_specimen", "gear_specimen", "mounting")
"""Keys a ``[[specimens]]`` entry may give for its fault (which physical gears carry it)."""
OPTION_KEYS = ("settle_s", "step_s", "encoder_ppr", "assembly_runout_um", "encoder_errors", "drive_ripple",
               "run_scatter")
"""Keys of the grid's [options] table (one value for every scenario)."""
GRID_DEFAULTS: dict[str, Any] = {"preset": "rig", "load_Nm": 0.0, "duration_s": 1.0, "seed": 0,
                                 "residual_drag_Nm": ds.default_residual_drag_Nm(),
                                 **ds.SPECIMEN_PARAMS, **ds.RELIEF_PARAMS}
OPTION_DEFAULTS: dict[str, Any] = {"settle_s": ds.DEFAULT_SETTLE_S, "step_s": ds.DEFAULT_STEP_S,
                                   "encoder_ppr": ds.DEFAULT_ENCODER_PPR,
                                   "assembly_runout_um": ds.DEFAULT_ASSEMBLY_RUNOUT_UM,
                                   "encoder_errors": ds.DEFAULT_ENCODER_ERRORS,
                                   "drive_ripple": ds.DEFAULT_DRIVE_RIPPLE,
                                   "run_scatter": ds.DEFAULT_RUN_SCATTER}
# the allowed range of each numeric key: cosim.limits.LIMITS (one table for the grid and the CLIs)


#: bytes of one sample of a recorded channel (every channel is float64 or int64, stored uncompressed)
SAMPLE_BYTES = 8
#: a scenario file's bytes besides its channels: the meta JSON (~13 kB as numpy's 4-byte characters) and
#: the zip headers of ~40 members
FILE_OVERHEAD_BYTES = 32 * 1024


def recording_bytes(duration_s: float, step_s: float, accel_fs_hz: float = sensors.ACCEL_FS_HZ) -> int:
    """Upper estimate of one scenario file's size in bytes for `duration_s` recorded seconds at the
    communication step `step_s` (s): every channel of the dataset on the step's time base (the rig's
    outputs `ds.RIG_CHANNELS` and the encoders' `ds.ENCODER_CHANNELS`) plus the accelerometer's
    channels (`ds.ACCEL_CHANNELS`) at `accel_fs_hz` (Hz), `SAMPLE_BYTES` a sample, plus
    `FILE_OVERHEAD_BYTES`. A real-rig file of 0.5 s at 1e-4 s is 1.51 MB against 1.52 MB estimated
    (an FMU without some of the outputs records fewer channels: less)."""
    steps = duration_s / step_s
    per_step = len(ds.RIG_CHANNELS) + len(ds.ENCODER_CHANNELS)
    return int(math.ceil(SAMPLE_BYTES * (per_step * steps + len(ds.ACCEL_CHANNELS) * duration_s * accel_fs_hz)
                         + FILE_OVERHEAD_BYTES))


#: bytes a recording takes per communication step at the nominal step (the accelerometer's share included)
BYTES_PER_STEP = (recording_bytes(1.0, ds.DEFAULT_STEP_S) - FILE_OVERHEAD_BYTES) * ds.DEFAULT_STEP_S

#: most communication steps one scenario may take (settle + recorded): 3600 s at the nominal 1e-4 s,
#: ~BYTES_PER_STEP each (~11 GB); more fails with a MemoryError mid-batch.
MAX_STEPS = int(round(LIMITS["duration_s"][1] / ds.DEFAULT_STEP_S))


def dataset_bytes(scenarios: Iterable[Scenario]) -> int:
    """Upper estimate of the bytes a dataset of these scenarios takes (`recording_bytes` of each)."""
    return sum(recording_bytes(p.duration_s, p.step_s) for p in scenarios)


def _size_text(n_bytes: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{n_bytes:.0f} bytes"


def disk_space_problem(scenarios: Iterable[Scenario], out_dir: str | os.PathLike, option: str = "out") -> str | None:
    """Why the dataset of `scenarios` will not fit into `out_dir` (None if it will): its estimate
    (`dataset_bytes` of the scenarios whose file is not there yet, so a resume counts only what is
    left) exceeds the free space of the filesystem holding `out_dir` (or its nearest existing parent)."""
    import shutil

    from cosim.outpaths import nearest_existing

    out = Path(out_dir).absolute()
    todo = [p for p in scenarios if not (out / ds.scenario_relpath(p.id)).is_file()]
    need = dataset_bytes(todo)
    where = nearest_existing(out)
    free = shutil.disk_usage(where).free
    if need <= free:
        return None
    longest = max(p.duration_s for p in todo)
    return (f"{option}: the dataset needs ~{_size_text(need)} ({len(todo)} scenarios to run, up to {longest:g} s "
            f"each, ~{BYTES_PER_STEP:.0f} bytes per step at {ds.DEFAULT_STEP_S:g} s), but the filesystem of "
            f"{where} has {_size_text(free)} free; shorten the grid or write the dataset elsewhere")


def run_length_problem(duration_s: float, settle_s: float, step_s: float, names=("duration_s", "settle_s", "step_s")
                       ) -> str | None:
    """Why a run of `settle_s` + `duration_s` at `step_s` cannot be simulated (None if it can): fewer
    than 10 recorded steps, or more than :data:`MAX_STEPS` steps in all. `names` tells the three as
    the user gives them (grid keys, or a CLI's options); None for settle and step (the demo's, which
    its user cannot change) tells the refusal as the range of the duration alone."""
    d, st, h = names
    n = (duration_s + settle_s) / step_s
    short = duration_s / step_s < 10
    if not short and n <= MAX_STEPS:
        return None
    if st is None and h is None:
        return (f"{d} must be in [{10 * step_s:g}, {MAX_STEPS * step_s - settle_s:g}] s (at least 10 communication "
                f"steps of {step_s:g} s; with the {settle_s:g} s settling run first, at most {MAX_STEPS:,} steps in "
                f"all), got {shown_number(duration_s)}")
    if short:
        return f"{d} must hold at least 10 steps of {h}={step_s:g} s, got {shown_number(duration_s)}"
    return (f"{d} + {st} must be at most {MAX_STEPS:,} steps of {h} (3600 s at 1e-4 s; the rig "
            f"records ~{BYTES_PER_STEP:.0f} bytes per step), got {shown_number(duration_s)} + "
            f"{shown_number(settle_s)} s at {h}={step_s:g} s = {n:,.0f} steps")


class GridError(ValueError):
    """A grid that cannot run; the message lists every problem, one per line, each naming its key."""


# ---------------------------------------------------------------------------------------------------
# grid


def _check_number(key: str, where: str, v: Any, problems: list[str]) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        problems.append(f"{where} must be a number {range_text(key)}, got {v!r}")
        return None
    x = float(v)
    ok = within_limits(key, x)
    if not ok:
        problems.append(f"{where} must be {range_text(key)}, got {v!r}")
        return None
    return x


def _check_fault(fault: str, preset: str, where: str, problems: list[str]) -> None:
    try:
        from gearte_physics.faults import parse_fault
    except ImportError:  # physics not there yet: check the word and the severity only
        word = ds.fault_class(fault)
        if word not in ds.FAULT_CLASSES:
            problems.append(f"{where} must start with one of {', '.join(ds.FAULT_CLASSES)}, got {fault!r}")
        return
    from cosim.limits import fault_number_problem

    if not isinstance(fault, str) or fault.lstrip().startswith("{"):   # JSON: the CLIs' own check and words
        why = fault_number_problem(fault, where, preset)
        if why:
            problems.append(why)
        return
    try:
        parse_fault(fault, preset=preset)
    except ValueError as exc:
        problems.append(f"{where} = {fault!r}: {exc}")
    except Exception as exc:  # a bug in the fault model: still report it as this key's problem
        problems.append(f"{where} = {fault!r}: cannot be built ({type(exc).__name__}: {exc})")


def _check_rig_limits(presets: list[str], speeds: list[float], loads: list[float],
                      problems: list[str], drags: list[float] | None = None) -> None:
    """The rig's own limits (brake and servo torque at each preset's ratio: `cosim.ssp`), checked for
    every grid value before anything runs, not by the first scenario that reaches them."""
    from cosim.ssp import default_rig_parameters

    seen = set()
    for preset in presets:
        for speed in speeds:
            for load in loads:
                for drag in (drags or [None]):
                    kw = {} if drag is None else {"residual_drag_Nm": drag}
                    try:
                        default_rig_parameters(preset, "healthy", speed, load, **kw)
                    except ValueError as exc:
                        msg = f"{exc} (preset {preset})"
                        if msg not in seen:
                            seen.add(msg)
                            problems.append(msg)


def tip_relief_problem(preset: str, tip_relief_um: float, tip_relief_length_mm: float, shape: str,
                       names: tuple[str, str] = ("tip_relief_um", "tip_relief_length_mm")) -> str | None:
    """Why a relief of both gears (grid units: amount µm, roll length mm, 0 = long relief; in LIMITS
    already) cannot run on `preset` (None if it can), naming `names` (the grid keys, or the CLI's
    options): a non-zero amount below ``tip_relief.MIN_RELIEF_M``, a length beyond the preset's active
    path of contact (whatever the amount), a slope beyond ``tip_relief.MAX_RELIEF_SLOPE`` (amount 0 has
    none). The SI values are those
    :func:`gear_parameters` hands the FMU, so the FMU accepts what passes here."""
    from gearte_physics import tip_relief as tr
    from gearte_physics.presets import get_preset

    um_name, mm_name = names
    amount_m, length_m = float(tip_relief_um) * 1e-6, float(tip_relief_length_mm) * 1e-3
    why = tr.amount_problem(tip_relief_um, um_name, scale=1e-6, unit="µm")
    if why:
        return why
    pair = get_preset(preset).pair
    if length_m > pair.active_length_m:
        return (f"{mm_name} must be 0 (long relief) or at most the active path of contact of preset {preset}, "
                f"{tr.bound_text(pair.active_length_m * 1e3, 'down')} mm, got {tip_relief_length_mm!r}")
    why = tr.relief_slope_problem(amount_m, length_m or tr.long_relief_length_m(pair), shape, um_name, mm_name,
                                  amount_scale=1e-6, length_scale=1e-3, amount_unit="µm", length_unit="mm",
                                  long=length_m == 0.0)
    return None if why is None else f"{why} (preset {preset})"


def _check_values(k: str, v: Any, where0: str, problems: list[str]) -> list[Any]:
    """The checked values of one grid key (a value or a non-empty list)."""
    vs = list(v) if isinstance(v, list) else [v]
    if not vs:
        problems.append(f"{where0} must be a value or a non-empty list, got []")
    checked = []
    for i, x in enumerate(vs):
        where = f"{where0}[{i}]" if isinstance(v, list) else where0
        if k == "tip_relief_shape":
            from gearte_physics.tip_relief import RELIEF_SHAPES
            if x not in RELIEF_SHAPES:
                problems.append(f"{where} must be one of {', '.join(RELIEF_SHAPES)}, got {x!r}")
                continue
            checked.append(x)
        elif k in ("preset", "fault"):
            if not isinstance(x, str) or not x.strip():
                problems.append(f"{where} must be a non-empty string, got {x!r}")
                continue
            checked.append(x.strip())
        elif k in INTEGER_LIMITS:
            lo, hi = INTEGER_LIMITS[k]
            if isinstance(x, bool) or not isinstance(x, int) or not (lo <= x <= hi):
                problems.append(f"{where} must be an integer in {integer_range_text(k)}, got {x!r}")
                continue
            checked.append(int(x))
        else:
            y = _check_number(k, where, x, problems)
            if y is not None:
                checked.append(y)
    return checked


def _specimen_units(obj: dict[str, Any], values: dict[str, list[Any]], problems: list[str]
                    ) -> list[dict[str, Any]]:
    """(fault, pinion_specimen, gear_specimen, mounting) combinations: crossed from the top-level keys,
    or listed per fault by ``[[specimens]]`` entries (each crossed within itself)."""
    unit_keys = ("fault",) + SPECIMEN_KEYS
    if "specimens" not in obj:
        return [dict(zip(unit_keys, c)) for c in itertools.product(*(values[k] for k in unit_keys))]
    entries = obj["specimens"]
    if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
        problems.append("specimens must be a non-empty array of tables ([[specimens]] with fault = ... and "
                        f"any of {', '.join(SPECIMEN_KEYS)}), got {entries!r}")
        return []
    for k in unit_keys:
        if k in obj:
            problems.append(f"{k}: give it either at the top level or in [[specimens]] entries, not both")
    units, faults = [], []
    for j, e in enumerate(entries):
        for k in e:
            if k not in unit_keys:
                close = difflib.get_close_matches(k, unit_keys, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                problems.append(f"specimens[{j}].{k}: unknown key{hint}; allowed: {', '.join(unit_keys)}")
        if "fault" not in e:
            problems.append(f"specimens[{j}].fault: required (the fault this specimen carries)")
            continue
        per = {k: (_check_values(k, e[k], f"specimens[{j}].{k}", problems) if k in e else
                   values[k]) for k in unit_keys}
        faults.extend(x for x in per["fault"] if x not in faults)
        units.extend(dict(zip(unit_keys, c)) for c in itertools.product(*(per[k] for k in unit_keys)))
    values["fault"] = faults
    return units


def expand_grid(obj: dict[str, Any]) -> list[Scenario]:
    """Validate a grid (the parsed TOML object) and return its scenarios (`cosim.scenario.Scenario`,
    normalised here once: the batch, its workers and the dataset writer share them).

    Crossed keys (top level): preset, fault, speed_rpm, load_Nm, duration_s, seed, residual_drag_Nm,
    accuracy_grade, pinion_specimen, gear_specimen, mounting, tip_relief_um, tip_relief_length_mm,
    tip_relief_shape; each a value or a non-empty list. `fault` and `speed_rpm` are required; the
    others default to preset "rig", load 0 N·m, duration 1 s, seed 0, the rig's residual drag
    (`cosim.ssp.RIG_RESIDUAL_DRAG_NM`), 0 for the specimen keys and unmodified teeth (tip relief 0 µm,
    0 = long relief, linear: `ds.RELIEF_PARAMS`, both gears alike). Instead of a top-level `fault`,
    ``[[specimens]]`` entries may say which physical gears carry which fault (each entry: `fault` and any of pinion_specimen / gear_specimen / mounting,
    each a value or a list crossed within the entry). Table ``[options]``: settle_s (0.2 s), step_s
    (1e-4 s), encoder_ppr (10,000 pulses/rev), assembly_runout_um (0), encoder_errors (true),
    drive_ripple (true: the servo's and the brake's torque ripple; false: an ideal drive and load),
    run_scatter (true: run-to-run scatter drawn from the seed, `cosim.scatter`; false: none).
    Table ``[scatter]``: any `cosim.scatter.RunScatter` magnitude (e.g. ``brake_fluctuation_rms_frac
    = 0.02``) instead of its sourced default, for every scenario (the id gets a ``-sc<hash>`` suffix).
    Table ``[housing]`` (`HOUSING_KEYS`): the housing modes as text (an impact-hammer fit,
    `gearte_physics.housing.MODES_GRAMMAR`), the coupling and the accelerometer's sensitivity, for
    every scenario (the id gets a ``-hs<hash>`` suffix).
    Key ``fmu_build`` (one value, `cosim.fmus.FMU_BUILDS`): the FMU build the grid runs on (default
    `cosim.fmus.DEFAULT_FMU_BUILD`), carried by each scenario as a run setting (`Scenario.fmu_build`),
    not a parameter: it changes neither the ids nor the params.
    Raises GridError listing every problem (unknown key, unknown fault word, impossible value,
    duplicate scenario).
    """
    if not isinstance(obj, dict):
        raise GridError(f"grid must be a table of keys, got {type(obj).__name__}")
    problems: list[str] = []
    allowed = set(GRID_KEYS) | {"options", "specimens", "baseline_seeds", "scatter", "housing", "fmu_build"}
    for k in obj:
        if k not in allowed:
            close = difflib.get_close_matches(k, sorted(allowed), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            problems.append(f"{k}: unknown grid key{hint}; allowed: {', '.join(GRID_KEYS)}, "
                            f"baseline_seeds, fmu_build, [[specimens]], [options], [scatter], [housing]")
    options = dict(OPTION_DEFAULTS)
    opt_obj = obj.get("options", {})
    if not isinstance(opt_obj, dict):
        problems.append(f"options must be a table ([options]), got {opt_obj!r}")
        opt_obj = {}
    for k, v in opt_obj.items():
        if k not in OPTION_KEYS:
            close = difflib.get_close_matches(k, OPTION_KEYS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            problems.append(f"options.{k}: unknown option{hint}; allowed: {', '.join(OPTION_KEYS)}")
            continue
        if k == "encoder_ppr":
            if isinstance(v, bool) or not isinstance(v, int) or not (1 <= v <= 2**24):
                problems.append(f"options.encoder_ppr must be an integer in [1, 16777216] pulses/rev, got {v!r}")
            else:
                options[k] = int(v)
            continue
        if k in ("encoder_errors", "drive_ripple", "run_scatter"):
            if not isinstance(v, bool):
                problems.append(f"options.{k} must be true or false, got {v!r}")
            else:
                options[k] = v
            continue
        x = _check_number(k, f"options.{k}", v, problems)
        if x is not None:
            options[k] = x

    overrides = _scatter_overrides(obj.get("scatter", {}), options["run_scatter"], problems)
    if overrides:
        options["scatter"] = overrides
    housing = housing_table(obj.get("housing", {}), problems)
    if housing:
        options["housing"] = housing
    if "fmu_build" in obj:          # one build per grid: a dataset is made by one FMU set
        from cosim.fmus import fmu_build_problem

        why = fmu_build_problem(obj["fmu_build"])
        if why:
            problems.append(why + (" (one build per grid)" if isinstance(obj["fmu_build"], list) else ""))
        else:
            options["fmu_build"] = obj["fmu_build"]

    values: dict[str, list[Any]] = {}
    for k in GRID_KEYS:
        if k not in obj:
            if k in GRID_DEFAULTS:
                values[k] = [GRID_DEFAULTS[k]]
            elif k == "fault" and "specimens" in obj:
                values[k] = []
            else:
                problems.append(f"{k}: required (a value or a list of values)")
                values[k] = []
            continue
        values[k] = _check_values(k, obj[k], k, problems)
    units = _specimen_units(obj, values, problems)

    try:
        from gearte_physics.presets import PRESET_NAMES
    except ImportError:
        PRESET_NAMES = ("table2", "rig")
    for i, p in enumerate(values["preset"]):
        if p not in PRESET_NAMES:
            problems.append(f"preset{'' if len(values['preset']) == 1 else f'[{i}]'} must be one of "
                            f"{', '.join(PRESET_NAMES)}, got {p!r}")
    good_presets = [p for p in values["preset"] if p in PRESET_NAMES]
    for i, f in enumerate(values["fault"]):
        for p in good_presets:
            before = len(problems)
            _check_fault(f, p, f"fault{'' if not isinstance(obj.get('fault'), list) else f'[{i}]'}"
                         f" (preset {p})", problems)
            if len(problems) > before:
                break
    _check_rig_limits(good_presets, values["speed_rpm"], values["load_Nm"], problems,
                      values.get("residual_drag_Nm"))
    for p in good_presets:          # a relief the physics accepts on this preset's geometry
        for um, mm, shape in itertools.product(values["tip_relief_um"], values["tip_relief_length_mm"],
                                               values["tip_relief_shape"]):
            why = tip_relief_problem(p, um, mm, shape)
            if why and why not in problems:
                problems.append(why)
    if "modes" in housing:          # each bearing seat against this preset's bearing (the FMU's check)
        for p in good_presets:
            why = housing_seat_problem(p, housing["modes"])
            if why and why not in problems:
                problems.append(why)
    for d in values["duration_s"]:
        why = run_length_problem(d, options["settle_s"], options["step_s"])
        if why:
            problems.append(why)

    scenarios, seen = [], {}
    if not problems:
        rest = [k for k in GRID_KEYS if k not in ("preset", "fault") + SPECIMEN_KEYS]
        for preset in values["preset"]:
            for unit in units:
                for combo in itertools.product(*(values[k] for k in rest)):
                    p = Scenario.from_params({"preset": preset, **unit, **dict(zip(rest, combo)), **options})
                    sid = p.id
                    raw = dict(zip(rest, combo))
                    if sid in seen and seen[sid] == p and float(raw["tip_relief_um"]) == 0.0 and any(
                            raw[k] != ds.RELIEF_PARAMS[k] for k in ("tip_relief_length_mm", "tip_relief_shape")):
                        continue      # a relief length or shape crossed with amount 0: the unmodified gears
                    if sid in seen:
                        problems.append(f"two grid entries give the same scenario {sid!r} (remove the "
                                        f"duplicate value of fault, a specimen key or a crossed key)")
                        break
                    seen[sid] = p
                    scenarios.append(p)
                if problems:
                    break
            if problems:
                break
    if not problems and "baseline_seeds" in obj:
        scenarios = add_baselines(scenarios, obj["baseline_seeds"], problems)
    if problems:
        raise GridError("grid is invalid:\n  " + "\n  ".join(problems))
    return scenarios


BASELINE_EXCLUDED = ("fault", "fault_class", "severity_pct", "seed")
"""What may differ between a scenario and its baseline (the same pinion before the fault, another run)."""


def _baseline_key(params: dict[str, Any]) -> tuple:
    """What a scenario shares with its baseline repeats: every parameter but `BASELINE_EXCLUDED`, as a
    hashable key (a table such as the grid's ``[scatter]`` magnitudes becomes its sorted items)."""
    def frozen(v: Any) -> Any:
        if isinstance(v, dict):
            return tuple(sorted((str(k), frozen(x)) for k, x in v.items()))
        if isinstance(v, (list, tuple)):
            return tuple(frozen(x) for x in v)
        return v

    return tuple(sorted((k, frozen(v)) for k, v in params.items() if k not in BASELINE_EXCLUDED))


def add_baselines(scenarios: list[Scenario], seeds: Any, problems: list[str]) -> list[Scenario]:
    """Grid key ``baseline_seeds``: each scenario gets healthy repeats of itself as its baseline.

    For every distinct (preset, specimens, mounting, speed, load, duration, options) of `scenarios`,
    healthy scenarios at each of `seeds` (>= 1 integers, none among the grid's seeds) are added once;
    every scenario of the grid gets ``baseline_of`` = the id of the repeat at the first seed (the
    others are found as the healthy scenarios of the same key without ``baseline_of``,
    `classifier.baseline`). Problems are appended to `problems` (nothing added then)."""
    vals = seeds if isinstance(seeds, list) else [seeds]
    good = []
    lo, hi = INTEGER_LIMITS["seed"]
    for i, v in enumerate(vals):
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            problems.append(f"baseline_seeds[{i}] must be an integer in [{lo}, {hi}], got {v!r}")
        elif v in good:
            problems.append(f"baseline_seeds[{i}] = {v} repeats baseline_seeds[{vals.index(v)}] (each baseline seed "
                            f"is one run)")
        else:
            good.append(v)
    clash = sorted({p["seed"] for p in scenarios} & set(good))
    if clash:
        problems.append(f"baseline_seeds must differ from the grid's seeds (a baseline is another run), "
                        f"both have {clash}")
    if not good or problems:
        if not good and not problems:
            problems.append("baseline_seeds must be a non-empty list of integers")
        return scenarios
    out, added = [], {}
    for p in scenarios:
        key = _baseline_key(p)
        if key not in added:
            added[key] = [p.replace(fault="healthy", seed=s, baseline_of=None) for s in good]
        out.append(dataclasses.replace(p, baseline_of=added[key][0].id))   # no derived field changes
    ids = {p.id for p in out}
    for reps in added.values():
        for r in reps:
            if r.id in ids:
                problems.append(f"baseline {r.id} is also a scenario of the grid")
                return scenarios
            out.append(r)
    return out


def load_grid(path: str | os.PathLike) -> list[Scenario]:
    """Read and validate a grid TOML file (docs/batch.md); returns its scenarios (`expand_grid`)."""
    from ._toml import tomllib

    p = Path(path)
    if not p.is_file():
        raise GridError(f"grid must be an existing TOML file, got {str(path)!r}")
    try:
        obj = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise GridError(f"grid {p} is not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise GridError(f"grid {p} is not UTF-8 text (TOML is UTF-8): byte {exc.start} is "
                        f"{exc.object[exc.start:exc.start + 1]!r}") from None
    except OSError as exc:
        raise GridError(f"grid {p} cannot be read ({exc.strerror or exc})") from None
    return expand_grid(obj)


# ---------------------------------------------------------------------------------------------------
# one scenario


def _import_here_too(mod: str):
    """Import `mod` as Python would, else from the working directory (as `python -m` finds it: a
    console script's path starts at its bin folder, so `gear-cosim batch --scenario my:fn` did not
    find the user's own my.py beside the grid, while the experiments' `python -m cosim.cli batch` did)."""
    try:
        return importlib.import_module(mod)
    except ModuleNotFoundError as exc:
        top = mod.partition(".")[0]
        cwd = os.getcwd()
        if exc.name != top or cwd in sys.path or "" in sys.path:
            raise
        sys.path.insert(0, cwd)
        try:
            return importlib.import_module(mod)
        except ModuleNotFoundError as again:
            if again.name == top:   # not there either: leave sys.path as it was
                sys.path.remove(cwd)
            raise exc from None


def resolve_scenario(scenario: str | Callable | None) -> Callable:
    """The scenario function: a callable, or "module:function" text (default `simulate_rig`)."""
    if callable(scenario):
        return scenario
    text = scenario or DEFAULT_SCENARIO
    mod, _, name = text.partition(":")
    if not mod or not name:
        raise ValueError(f"scenario must be 'module:function', got {text!r}")
    try:
        module = _import_here_too(mod)
    except ImportError as exc:
        raise ValueError(f"scenario {text!r}: module {mod!r} cannot be imported ({exc})") from None
    fn = getattr(module, name, None)
    if not callable(fn):
        raise ValueError(f"scenario {text!r}: module {mod!r} has no function {name!r}")
    return fn


def gear_teeth(preset: str) -> tuple[int, int]:
    try:
        from gearte_physics.presets import get_preset

        pair = get_preset(preset).pair
        return int(pair.pinion.teeth), int(pair.gear.teeth)
    except ImportError:
        return {"rig": (50, 150), "table2": (19, 48)}[preset]


def scenario_arrays(rig_out: dict[str, np.ndarray], params: Scenario | dict[str, Any]
                    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Rig outputs → dataset arrays (channels of docs/dataset.md) and the extra meta entries.

    Renames the FMU outputs (`dataset.RIG_CHANNELS`), puts `time_s` at 0, adds the encoders' counts
    and both measured TE channels (grating offsets drawn from the seed; with `encoder_errors`, each
    encoder's disc eccentricity and coupling misalignment drawn from `mounting`,
    `sensors.encoder_mountings`) and the accelerometer channels at 10.24 kHz: of the housing
    acceleration `a_housing` when the GearPair FMU has that output (band-limited before sampling),
    else of the pinion-centre point value `ay_p` (aliased: docs/physics.md, "Housing accelerometer
    chain"). With `run_scatter` the measurement chain carries the run's scatter (`cosim.scatter`:
    accelerometer gain, noise and quantisation, the counter clock's error), drawn from the seed and
    recorded in the meta.
    """
    p = Scenario.of(params)
    run_scatter, run_draw = scatter_of(p)
    missing = [k for k in ("time_s", "theta_in", "theta_out") if k not in rig_out]
    if "ay_p" not in rig_out and "a_housing" not in rig_out:
        missing.append("a_housing or ay_p")
    if missing:
        raise ValueError(f"rig output must contain {', '.join(missing)} (got {', '.join(sorted(rig_out))})")
    arrays: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    n = len(np.asarray(rig_out["time_s"]))
    for name, value in rig_out.items():
        a = np.asarray(value, dtype=float)
        if a.shape != (n,):
            raise ValueError(f"rig output {name!r} must have shape ({n},) like time_s, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"rig output {name!r} has non-finite values")
        channel, unit = ds.RIG_CHANNELS.get(name, (name, "unknown"))
        arrays[channel], units[channel] = a, unit
    arrays["time_s"] = arrays["time_s"] - arrays["time_s"][0]
    z1, z2 = gear_teeth(p.preset)
    rng = np.random.default_rng(p.seed)
    off_in, off_out = (float(x) for x in rng.uniform(-0.5, 0.5, 2))
    cpr = sensors.QUADRATURE * p.encoder_ppr
    m_in, m_out = sensors.encoder_mountings(p.mounting) if p.encoder_errors else (None, None)
    enc = sensors.encoders(arrays["theta_in_rad"], arrays["theta_out_rad"], z1, z2, counts_per_rev=cpr,
                           offset_in_counts=off_in, offset_out_counts=off_out, fs_hz=1.0 / p.step_s,
                           mounting_in=m_in, mounting_out=m_out, clock_hz=_scatter.timer_clock_hz(run_draw))
    for k in ds.ENCODER_CHANNELS:
        arrays[k], units[k] = enc[k], ds.UNITS[k]
    fs = 1.0 / p.step_s
    measures = "a_housing" if "a_housing" in arrays else "ay_p"
    acc_kw = _scatter.accelerometer_kwargs(run_scatter, run_draw)
    sens = accel_sensitivity_of(p)
    acc = sensors.accelerometer(arrays["a_housing" if measures == "a_housing" else "ay_p_m_per_s2"], fs_in_hz=fs,
                                sensitivity_V_per_m_per_s2=sens, **acc_kw)
    for k in ds.ACCEL_CHANNELS:
        arrays[k], units[k] = acc[k], ds.UNITS[k]
    extra = {"fs_hz": fs, "accel_fs_hz": sensors.ACCEL_FS_HZ, "z1": z1, "z2": z2, "units": units,
             "encoder_counts_per_rev": cpr,
             "encoder_offset_counts": {"in": off_in, "out": off_out},
             "encoder_mounting": None if m_in is None else {"mounting": p.mounting, "in": m_in.to_dict(),
                                                            "out": m_out.to_dict()},
             "te_sign": "TE = theta_in*z1/z2 - theta_out (> 0: output lags)",
             "run_scatter": None if run_draw is None else {"magnitudes": run_scatter.to_dict(),
                                                           "draws": run_draw.to_dict()},
             "clipped_fraction": {"accel_m_per_s2": acc["clipped_fraction"]},
             "channel_range": {"accel_m_per_s2": [float(x) for x in acc["channel_range"]]},
             "accelerometer": {"measures": measures, "sensitivity_V_per_m_per_s2": sens,
                               "daq_range_V": acc_kw.get("daq_range_V", sensors.DAQ_RANGE_V),
                               "range_m_per_s2": acc_kw.get("daq_range_V", sensors.DAQ_RANGE_V) / sens,
                               "note": ("housing acceleration after sensor and anti-aliasing filter"
                                        if measures == "a_housing" else
                                        "pinion-centre point value, point-sampled without anti-aliasing")}}
    return arrays, extra


def _scatter_overrides(obj: Any, run_scatter: bool, problems: list[str]) -> dict[str, float]:
    """The grid's ``[scatter]`` table: `cosim.scatter.RunScatter` fields and their values, checked
    by `RunScatter` itself (each problem names ``scatter.<field>``)."""
    if not isinstance(obj, dict):
        problems.append(f"scatter must be a table ([scatter]) of RunScatter magnitudes, got {obj!r}")
        return {}
    names = [f.name for f in dataclasses.fields(_scatter.RunScatter)]
    out: dict[str, float] = {}
    for k, v in obj.items():
        if k not in names:
            close = difflib.get_close_matches(k, names, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            problems.append(f"scatter.{k}: unknown magnitude{hint}; allowed: {', '.join(names)}")
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            problems.append(f"scatter.{k} must be a number, got {v!r}")
        else:
            try:
                _scatter.check_magnitude(k, v)
            except ValueError as exc:
                problems.append(f"scatter.{exc}")
            else:
                out[k] = float(v)
    if out and len(out) == len(obj):
        try:   # the conditions between magnitudes (friction's 3-sigma draw)
            dataclasses.replace(_scatter.RunScatter.rig(), **{k: int(v) if k == "daq_bits" else v
                                                              for k, v in out.items()})
        except ValueError as exc:
            problems.append(f"scatter: {exc}")
    if out and not run_scatter:
        problems.append("scatter: a [scatter] table needs options.run_scatter = true (it is false)")
    return out


HOUSING_KEYS = {
    "modes": "housing modes as text, gearte_physics.housing.MODES_GRAMMAR (default: the FMU's DEFAULT_MODES)",
    "coupling": "'two-way' (default: the bearing seats move with the housing) or 'one-way' (fixed seats)",
    "accel_sensitivity_V_per_m_per_s2": "the accelerometer's sensitivity in [1e-5, 1] V/(m/s²) (default the "
                                        "paper's 10.25e-3; a ±500 g PCB 352C03 is 1.02e-3): with the DAQ's "
                                        "±range it sets the channel's range in m/s²",
}
"""Keys of the grid's ``[housing]`` table."""


def housing_table(obj: Any, problems: list[str]) -> dict[str, Any]:
    """The grid's ``[housing]`` table, checked (each problem names ``housing.<key>`` and its range)."""
    if not isinstance(obj, dict):
        problems.append(f"housing must be a table ([housing]) of {', '.join(HOUSING_KEYS)}, got {obj!r}")
        return {}
    out: dict[str, Any] = {}
    for k, v in obj.items():
        if k not in HOUSING_KEYS:
            close = difflib.get_close_matches(k, list(HOUSING_KEYS), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            problems.append(f"housing.{k}: unknown key{hint}; allowed: {', '.join(HOUSING_KEYS)}")
        elif k == "modes":
            from gearte_physics.housing import echo_text, parse_modes
            try:
                if not isinstance(v, str):
                    raise ValueError(f"housing_modes must be text, got {echo_text(v)}")
                parse_modes(v)
            except ValueError as exc:
                problems.append(f"housing.modes: {exc}")
            else:
                out[k] = v
        elif k == "coupling":
            if v not in ("two-way", "one-way"):
                problems.append(f"housing.coupling must be 'two-way' or 'one-way', got {v!r}")
            else:
                out[k] = v
        else:
            ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) and 1e-5 <= v <= 1.0
            if not ok:
                problems.append(f"housing.{k} must be a number in [1e-05, 1] V/(m/s²), got {v!r}")
            else:
                out[k] = float(v)
    return out


def housing_seat_problem(preset: str, modes_text: str) -> str | None:
    """Why the ``[housing]`` modes cannot be the housing of `preset`'s bearings (None if they can):
    ``gearte_physics.housing.seat_stiffness_problem``, the check the GearPair FMU makes."""
    from gearte_physics.housing import parse_modes, seat_stiffness_problem
    from gearte_physics.presets import get_preset

    kb = get_preset(preset).bearing_stiffness_N_per_m
    why = seat_stiffness_problem(parse_modes(modes_text), (kb, kb), what="housing.modes")
    return f"{why} (preset {preset})" if why else None


def housing_gear_values(params: Scenario | dict[str, Any]) -> dict[str, Any]:
    """GearPair parameters of a scenario's ``[housing]`` table: ``housing_modes`` and ``housing``
    (2 for one-way); {} without the table (the FMU's defaults: two-way, default modes)."""
    h = dict(Scenario.of(params).housing)
    out: dict[str, Any] = {}
    if "modes" in h:
        out["housing_modes"] = h["modes"]
    if h.get("coupling") == "one-way":
        out["housing"] = 2
    return out


def accel_sensitivity_of(params: Scenario | dict[str, Any]) -> float:
    """The accelerometer's sensitivity of a scenario (V per m/s²): its ``[housing]`` value or the paper's."""
    h = dict(Scenario.of(params).housing)
    return float(h.get("accel_sensitivity_V_per_m_per_s2", sensors.ACCEL_SENSITIVITY_V_PER_M_PER_S2))


def scatter_of(params: Scenario | dict[str, Any]) -> tuple[_scatter.RunScatter, _scatter.RunDraw | None]:
    """The run-to-run scatter of a scenario (`RunScatter.rig`, with the grid's ``[scatter]``
    magnitudes, when `run_scatter`; else none) and its draws (None without scatter): from the
    scenario's seed and its id, so two scenarios are two independent measurements, and the same
    scenario gives the same bytes."""
    p = Scenario.of(params)
    if not p.run_scatter:
        sc = _scatter.RunScatter.none()
    else:
        rig = _scatter.RunScatter.rig()
        over = {k: type(getattr(rig, k))(v) for k, v in p.scatter}
        sc = dataclasses.replace(rig, **over)
    return sc, _scatter.draw(sc, p.seed, key=p.id)   # every scenario its own measurement


def gear_parameters(params: Scenario | dict[str, Any]) -> dict[str, int | float]:
    """The GearPair parameters a scenario sets from its grid keys: `GEAR_PARAMETER_KEYS` (same names)
    and, when set, the tip relief keys (`ds.RELIEF_PARAMS`: both gears' ``tip_relief_p`` /
    ``tip_relief_g`` in m, ``tip_relief_length_p`` / ``_g`` in m, ``tip_relief_shape`` its index)."""
    p = Scenario.of(params)
    out: dict[str, int | float] = {k: int(getattr(p, k)) for k in GEAR_PARAMETER_KEYS}
    given = {k: getattr(p, k) for k in ds.RELIEF_PARAMS if getattr(p, k) is not None}
    if given:
        from gearte_physics.tip_relief import RELIEF_SHAPES
        r = {**ds.RELIEF_PARAMS, **given}
        for g in ("p", "g"):
            out[f"tip_relief_{g}"] = float(r["tip_relief_um"]) * 1e-6
            out[f"tip_relief_length_{g}"] = float(r["tip_relief_length_mm"]) * 1e-3
        out["tip_relief_shape"] = RELIEF_SHAPES.index(r["tip_relief_shape"])
    return out


def gate_gear_parameters(gear_params: dict[str, int], known: set[str] | None) -> dict[str, int]:
    """The gear parameters to pass to an FMU that declares `known` variables (None: pass all).

    A parameter the FMU does not declare is dropped when it has its default value (today's FMU
    behaves as that default); any other value is an error naming the parameter, since that FMU
    cannot honour it (a GearPair built before the specimen parameters existed)."""
    if known is None:
        return dict(gear_params)
    relief = [k for k in gear_params if k not in ds.SPECIMEN_PARAMS and k not in known]
    if relief:      # tip relief keys are present only with a relief: an FMU without them cannot run it
        raise ValueError(f"{', '.join(relief)}: this GearPair.fmu has no tip relief parameters (it was built "
                         f"before them); rebuild the FMUs with this version, or leave tip_relief_um at 0")
    out, bad = {}, []
    for k, v in gear_params.items():
        if k in known:
            out[k] = v
        elif v != ds.SPECIMEN_PARAMS[k]:
            bad.append(f"{k} = {v}")
    if bad:
        raise ValueError(f"{', '.join(bad)}: this GearPair.fmu has no parameter of that name (it was "
                         f"built by an earlier version); rebuild the FMUs with this version, or "
                         f"leave the key at its default {', '.join(f'{k} = {ds.SPECIMEN_PARAMS[k]}' for k in gear_params if k not in known)}")
    return out


def run_scenario(params: Scenario | dict[str, Any], scenario: str | Callable | None = None,
                 fmu_dir: str | None = None, fmu_guids: dict[str, str] | None = None,
                 project_version: str | None = None, fmu_build: str | None = None) -> dict[str, Any]:
    """Run one scenario; never raises. Returns {"id", "status", "data" (npz bytes), "sha256",
    "error", "wall_s"}; status "done" or "failed" (error = "ExceptionType: message"). `params` is
    the batch's `Scenario` (a dict is normalised first); `fmu_build`, the build of the FMUs in
    `fmu_dir`, is recorded in the file's meta (none: no FMU ran)."""
    t0 = time.perf_counter()
    p = Scenario.of(params)
    sid = p.id
    try:
        fn = resolve_scenario(scenario)
        kwargs = dict(preset=p.preset, fault=p.fault, speed_rpm=p.speed_rpm, load_Nm=p.load_Nm,
                      duration_s=p.duration_s, settle_s=p.settle_s, step_s=p.step_s,
                      residual_drag_Nm=p.residual_drag_Nm, drive_ripple=p.drive_ripple)
        runout = assembly_runout(p.assembly_runout_um, p.seed)
        kwargs.update(runout)   # GearPair parameters (none when the option is 0)
        run_scatter, run_draw = scatter_of(p)
        kwargs.update(_scatter.gear_values(run_scatter, run_draw))    # the run's friction coefficient
        fluct = _scatter.fmu_values(run_scatter, run_draw)           # the drive's and load's wander
        if fluct:
            kwargs["scatter_values"] = fluct
        known = None
        if scenario in (None, DEFAULT_SCENARIO):   # the real rig: pass only what its GearPair knows
            gp = Path(fmu_dir if fmu_dir is not None else default_fmu_dir()) / "GearPair.fmu"
            known = fmu_parameter_names(gp) if gp.is_file() else None
        gear = gate_gear_parameters(gear_parameters(p), known)
        kwargs.update(gear)
        kwargs.update(housing_gear_values(p))    # the [housing] table's modes and coupling, when given
        if fmu_dir is not None:
            kwargs["fmu_dir"] = fmu_dir
        out = fn(**kwargs)
        arrays, extra = scenario_arrays(out, p)
        extra["gear_parameters"] = gear
        if runout:
            extra["assembly_runout"] = runout
        if fmu_build is not None:
            extra["fmu_build"] = fmu_build
        meta = ds.scenario_meta(p, fmu_guids=fmu_guids, project_version=project_version, **extra)
        data = ds.encode_scenario(arrays, meta)
        import hashlib

        return {"id": sid, "status": "done", "data": data, "sha256": hashlib.sha256(data).hexdigest(),
                "error": None, "wall_s": time.perf_counter() - t0, "pid": os.getpid()}
    except Exception as exc:  # a failed scenario is data, not a crash
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        return {"id": sid, "status": "failed", "data": None, "sha256": None,
                "error": f"{type(exc).__name__}: {exc}{where}", "wall_s": time.perf_counter() - t0,
                "pid": os.getpid()}


def assembly_runout(max_runout_um: float, seed: int) -> dict[str, float]:
    """Eccentricities of one assembly of the gear pair, drawn from the scenario seed.

    The paper's rig was dismounted and re-mounted between trials; every mounting leaves each gear
    with its own eccentricity (runout), which puts TE components at both shaft rates (the paper's
    3.33 and 10 Hz lines, Figure 25). With ``max_runout_um`` > 0 each gear gets an eccentricity
    uniform in [0.25, 1] x ``max_runout_um`` µm and a phase uniform in [0, 2 pi), from a random
    stream of its own (seed, 1), so scenarios with different seeds are different assemblies.

    Returns the GearPair parameters (``runout_p``, ``runout_phase_p``, ``runout_g``,
    ``runout_phase_g``; m and rad), or {} when ``max_runout_um`` is 0.
    """
    if not max_runout_um:
        return {}
    rng = np.random.default_rng([int(seed), 1])
    e_p, e_g = rng.uniform(0.25, 1.0, 2) * max_runout_um * 1e-6
    ph_p, ph_g = rng.uniform(0.0, 2.0 * math.pi, 2)
    return {"runout_p": float(e_p), "runout_phase_p": float(ph_p),
            "runout_g": float(e_g), "runout_phase_g": float(ph_g)}


# ---------------------------------------------------------------------------------------------------
# a synthetic stand-in for the rig (tests, pipelines without FMUs)


def synthetic_rig(preset: str = "rig", fault: str = "healthy", speed_rpm: float = 600.0,
                  load_Nm: float = 0.0, duration_s: float = 1.0, settle_s: float = 0.2,
                  step_s: float = 1e-4, fmu_dir=None, record=None, residual_drag_Nm: float | None = None,
                  drive_ripple: bool = True, **gear_overrides) -> dict[str, np.ndarray]:
    """A fast analytic stand-in with `simulate_rig`'s signature and output names. NOT the physics.

    GearPair parameter overrides (``gear_overrides``, e.g. runout) are accepted and ignored; the
    residual drag adds to the load (default: the rig's). With ``accuracy_grade`` > 0 the pinion
    ``pinion_specimen`` adds its own TE pattern at shaft orders 1..Z1/2 (0.05 µm x sqrt(2)^(grade-5),
    a stand-in for pitch errors, drawn from the specimen number). ``a_housing`` is the same analytic
    vibration as ``ay_p`` (a stand-in for the housing channel).

    Constant speed; TE = static deflection (grows with load) + a mesh-rate ripple + a per-revolution
    dip on the faulty tooth (deeper for broken than for crack, two dips for double-crack, a wider
    shallow one for pitting); vibration = the second time derivative of the TE ripple along the line
    of action. Deterministic. For exercising batches, datasets and classifiers quickly.
    """
    z1, z2 = gear_teeth(preset)
    n = int(round(duration_s / step_s))
    t = settle_s + np.arange(n) * step_s
    w_in = speed_rpm * 2 * np.pi / 60.0
    theta_in = w_in * t
    rb1 = 0.5 * z1 * 1e-3 * math.cos(math.radians(20.0))
    mesh = np.cos(z1 * theta_in)
    drag = ds.default_residual_drag_Nm() if residual_drag_Nm is None else float(residual_drag_Nm)
    static = 1e-6 * (1.0 + 0.2 * (load_Nm + drag - ds.default_residual_drag_Nm()))
    te = static + 0.1e-6 * mesh
    word = ds.fault_class(fault)
    depth = {"healthy": 0.0, "crack": 0.15e-6, "pitting": 0.05e-6, "broken": 0.6e-6,
             "double-crack": 0.15e-6}.get(word, 0.1e-6)
    width = (2 * np.pi / z1) * (1.5 if word == "pitting" else 0.6)
    phase = np.mod(theta_in, 2 * np.pi)
    dips = [0.0] if word != "double-crack" else [0.0, 2 * (2 * np.pi / z1)]
    for c in dips:
        te = te + depth * np.exp(-0.5 * ((phase - np.pi - c) / (width / 4)) ** 2)
    grade = int(gear_overrides.get("accuracy_grade", 0) or 0)
    if grade > 0:   # the physical pinion's own errors (stand-in): a pattern fixed by its number
        srng = np.random.default_rng(np.random.SeedSequence([0x53594E, int(gear_overrides.get("pinion_specimen", 0))]))
        size = 0.05e-6 * math.sqrt(2.0) ** (grade - 5)
        for k in range(1, z1 // 2 + 1):
            te = te + size / k * srng.uniform(0, 1) * np.cos(k * theta_in + srng.uniform(0, 2 * np.pi))
    te_dyn = te - static
    ay = -np.gradient(np.gradient(te_dyn, step_s), step_s) * 0.05
    theta_out = (theta_in * rb1 - te) / (rb1 * z2 / z1)
    out = {"time_s": t, "theta_in": theta_in, "theta_out": theta_out,
           "omega_in": np.full(n, w_in), "omega_out": np.full(n, w_in * z1 / z2),
           "TE": te, "DTE": te * 1.05, "TE_angle": te / (rb1 * z2 / z1), "y_p": -te * 0.3,
           "ay_p": ay, "a_housing": ay, "tau_in": np.full(n, load_Nm * z1 / z2), "tau_load": np.full(n, load_Nm)}
    return out


# ---------------------------------------------------------------------------------------------------
# FMU identity: the FMU files' sha256 (the GUIDs, derived from the sources, recorded beside them)


def default_fmu_dir() -> Path:
    """Where the rig looks for its FMUs: `cosim.fmus.resolve_fmu_dir()` ($GEARTE_FMU_DIR, else the
    per-user cache, built on first use)."""
    from cosim.fmus import resolve_fmu_dir

    return resolve_fmu_dir(None)


def fmu_guids(fmu_dir: str | os.PathLike | None) -> dict[str, str]:
    """{model name: guid} of the `.fmu` files in `fmu_dir` (read from each modelDescription.xml).

    Information only (manifest ``fmu_guids``, every scenario file's meta): the identity of the FMUs
    a batch ran is their bytes, :func:`fmu_checksums`."""
    out: dict[str, str] = {}
    if fmu_dir is None or not Path(fmu_dir).is_dir():
        return out
    for stem, data in _run_fmu_bytes(fmu_dir):
        with contextlib.suppress(Exception):
            with zipfile.ZipFile(io.BytesIO(data)) as z:
                root = ET.fromstring(z.read("modelDescription.xml"))
            out[root.get("modelName") or stem] = root.get("guid", "")
    return out


def fmu_checksums(fmu_dir: str | os.PathLike | None) -> dict[str, str]:
    """{file stem: sha256} of the `.fmu` files in `fmu_dir`: the identity of the FMUs a batch runs
    (manifest ``fmu_sha256``). The FMUs are built deterministically (docs/fmu.md, "FMU identity"), so
    the same version built twice (the cache, ``build-fmu --out``, another machine) has the same."""
    if fmu_dir is None or not Path(fmu_dir).is_dir():
        return {}
    return {stem: hashlib.sha256(data).hexdigest() for stem, data in _run_fmu_bytes(fmu_dir)}


def _run_fmu_bytes(fmu_dir: str | os.PathLike) -> list[tuple[str, bytes]]:
    """(stem, bytes) of the FMUs a batch over `fmu_dir` runs: the loose `.fmu` files (:func:`_run_fmus`),
    or, in a folder that holds only ``GearRig.ssp``, the FMUs that SSP carries (the same bytes as the
    loose files of a build folder), so that a resume can tell other FMUs either way."""
    from cosim.ssp import SSP_NAME

    loose = [f for f in _run_fmus(fmu_dir) if f.is_file()]
    if loose:
        return [(f.stem, f.read_bytes()) for f in loose]
    ssp = Path(fmu_dir) / SSP_NAME
    out = []
    with contextlib.suppress(OSError, zipfile.BadZipFile):
        with zipfile.ZipFile(ssp) as z:
            for n in sorted(z.namelist()):
                if n.startswith("resources/") and n.endswith(".fmu"):
                    out.append((Path(n).stem, z.read(n)))
    return out


def _run_fmus(fmu_dir: str | os.PathLike) -> list[Path]:
    """The `.fmu` files of `fmu_dir` a batch runs: all but ``GearRig.fmu``, the rig as one FMU over the
    same three (`cosim.rig_fmu`), which the master does not run."""
    from cosim.rig_fmu import FMU_NAME

    return [f for f in sorted(Path(fmu_dir).glob("*.fmu")) if f.name != FMU_NAME]


def other_fmus(old: dict | None, sums: dict[str, str], guids: dict[str, str], build: str | None = None) -> bool:
    """Whether the manifest ``old`` was made with other FMUs than those of checksums ``sums`` (and of
    FMU build ``build``: another build is other FMUs, whatever else).

    A manifest written before gearte recorded FMU checksums (no ``fmu_sha256``) is compared by its
    GUIDs, its identity then; no FMUs on this side (a synthetic scenario) never differ."""
    if old is None or not sums:
        return False
    if other_build(old, build):
        return True
    if "fmu_sha256" in old:
        return old.get("fmu_sha256") != sums
    return old.get("fmu_guids", {}) != guids


def other_build(old: dict | None, build: str | None) -> str | None:
    """The FMU build the manifest ``old`` records when it is another than ``build`` (else None; a
    manifest from before builds were recorded names none: its checksums tell)."""
    was = (old or {}).get("fmu_build")
    return was if was is not None and build is not None and was != build else None


def _other_fmus_text(old: dict, build: str | None) -> str:
    was = other_build(old, build)
    return (f"the {was} FMUs, this batch runs the {build} FMUs" if was else "other FMUs (other FMU checksums)")


# ---------------------------------------------------------------------------------------------------
# the batch


@dataclass
class BatchResult:
    """What a batch did: counts, the manifest's path and its scenario entries."""

    out_dir: Path
    n_total: int
    n_done: int
    n_failed: int
    n_kept: int
    entries: list[dict[str, Any]] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [e for e in self.entries if e["status"] == "failed"]


def _lock(out: Path):
    import fcntl

    f = open(out / ".lock", "a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        raise ValueError(f"out: dataset {out} is being written by another batch (lock {out / '.lock'})") from None
    return f


def _other_entries(out: Path, scenarios: list[Scenario], old: dict | None, guids: dict[str, str],
                   sums: dict[str, str] | None = None, build: str | None = None) -> list[dict]:
    """The entries of an earlier grid in `out` that this grid does not run (kept: merged).

    Raises ValueError (one line, before anything is written) when they were made with other FMUs:
    one manifest describes one set of FMUs, so such a dataset cannot take this grid."""
    if old is None:
        return []
    ids = {p.id for p in scenarios}
    other = [e for e in old.get("scenarios", []) if e.get("id") not in ids]
    if other and other_fmus(old, sums or {}, guids, build):
        raise ValueError(f"out: dataset {out} holds {len(other)} scenarios of another grid made with "
                         f"{_other_fmus_text(old, build)}; write this grid into a new folder")
    return other


def scenario_name(scenario: str | Callable | None) -> str:
    """The scenario function as the manifest records it: ``"module:function"``."""
    if scenario is None:
        return DEFAULT_SCENARIO
    if callable(scenario):
        return f"{getattr(scenario, '__module__', '?')}:{getattr(scenario, '__qualname__', repr(scenario))}"
    return str(scenario)


def _plan(out: Path, scenarios: list[Scenario], old: dict | None, guids: dict[str, str], adopt: bool = True,
          sums: dict[str, str] | None = None, build: str | None = None
          ) -> tuple[list[dict], list[Scenario], int, list[str]]:
    """Entries for every scenario (kept ones 'done', others 'pending'), the list to run, the number
    kept and the ids of done files whose content no longer matches their recorded sha256 (rerun).

    Nothing is kept from a run made with other FMUs (:func:`other_fmus`: other FMU checksums). A
    file on disk without a done manifest entry (a run killed between writing the file and the
    manifest) is adopted if it reads back with the same parameters; a file whose done entry
    records another sha256 is never adopted: it changed after it was written, so it is rerun."""
    same_fmus = not other_fmus(old, sums or {}, guids, build)
    old_entries = {e.get("id"): e for e in (old or {}).get("scenarios", [])} if same_fmus else {}
    adopt = adopt and same_fmus   # a file left by a run with other FMUs is theirs: never adopted
    entries, to_run, kept, changed = [], [], 0, []
    for p in scenarios:
        sid = p.id
        e = old_entries.get(sid)
        if e is not None and p == e.get("params") and ds.verify_entry(out, e):
            entries.append(e)
            kept += 1
            continue
        path = out / ds.scenario_relpath(sid)
        recorded = e is not None and e.get("status") == "done" and bool(e.get("sha256"))
        if path.is_file():
            if recorded:  # the manifest recorded another content: never adopt it
                if p == e.get("params"):
                    changed.append(sid)
            elif adopt:  # written before the manifest was updated (killed run): adopt if it reads back
                try:
                    sc = ds.read_scenario(path)
                    if p == sc.meta.get("params") and (not guids or sc.meta.get("fmu_guids") == guids) \
                            and sc.meta.get("fmu_build", build) == build:
                        entries.append(ds.scenario_entry(p, "done", sha256=ds.sha256_file(path),
                                                         wall_s=None, adopted=True))
                        kept += 1
                        continue
                except ds.DatasetError:
                    pass
            with contextlib.suppress(OSError):
                path.unlink()
        entries.append(ds.scenario_entry(p, "pending"))
        to_run.append(p)
    return entries, to_run, kept, changed


def _batch_fmu_build(asked: str | None, scenarios: list[Scenario]) -> str | None:
    """The FMU build a batch is asked for: `asked` (``fmu_build=``, ``--fmu-build``), else the one its
    scenarios carry (the grid key), else None (the folder's, or `cosim.fmus.DEFAULT_FMU_BUILD`)."""
    from cosim.fmus import check_fmu_build

    if asked is not None:
        return check_fmu_build(asked)
    wanted = sorted({p.fmu_build for p in scenarios if p.fmu_build is not None})
    if len(wanted) > 1:
        raise ValueError(f"fmu_build: the scenarios ask for {' and '.join(wanted)}; one dataset is made by one "
                         f"FMU build (run them into two folders)")
    return wanted[0] if wanted else None


def _json_fault_build(json_faults: list[str]) -> str | None:
    """The build a rig batch that names none runs when some of its faults are the JSON form (which
    the native GearPair does not parse; `json_faults`: those scenarios' ids): `cosim.fmus.JSON_FAULT_BUILD`,
    said once on stderr; else None (the default build)."""
    from cosim.fmus import JSON_FAULT_BUILD

    if not json_faults:
        return None
    print(f"batch: {len(json_faults)} scenario(s) give the fault in the JSON form, which only the {JSON_FAULT_BUILD} GearPair "
          f"parses: the batch runs the {JSON_FAULT_BUILD} FMUs", file=sys.stderr)
    return JSON_FAULT_BUILD


def _recorded_fmu_build(out: Path) -> str | None:
    """The FMU build the dataset in `out` records (its manifest's ``fmu_build``), or None (no dataset,
    an unreadable manifest: the checks further on report it, or one from before builds were
    recorded). A resume that names no build (no ``--fmu-build``, no grid key, no ``--fmu-dir``) runs
    the build that made the dataset, not `cosim.fmus.DEFAULT_FMU_BUILD`, so that changing the default
    never reruns a dataset."""
    from cosim.fmus import FMU_BUILDS

    if not (out / ds.MANIFEST_NAME).is_file():
        return None
    try:
        was = ds.read_manifest(out).get("fmu_build")
    except (ds.DatasetError, OSError, ValueError, AttributeError):
        return None
    return was if was in FMU_BUILDS else None


def _write_grid_text(out: Path, text: str) -> Path:
    """``grid.toml`` holds the first grid run into `out`; a different later grid is kept beside it as
    ``grid-<sha256[:8]>.toml`` (a merged dataset keeps every grid it was made from)."""
    import hashlib

    first = out / "grid.toml"
    if not first.is_file() or first.read_text() == text:
        target = first
    else:
        target = out / f"grid-{hashlib.sha256(text.encode()).hexdigest()[:8]}.toml"
    if not (target.is_file() and target.read_text() == text):
        ds.atomic_write_bytes(target, text.encode())
    return target


def _watch_parent(parent_pid: int) -> None:  # in worker processes: exit when the batch parent dies
    # Ctrl-C reaches the whole process group: the batch process handles it (stops the workers, keeps
    # the finished results); a worker must not print its own KeyboardInterrupt traceback
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def loop():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(0.25)

    threading.Thread(target=loop, daemon=True).start()


def run_batch(scenarios: Iterable[Scenario | dict[str, Any]], out_dir: str | os.PathLike, *,
              workers: int | None = None, scheduler: str | Any | None = None,
              scenario: str | Callable | None = None, fmu_dir: str | os.PathLike | None = None,
              progress: bool = True, grid_text: str | None = None, processes: bool = True,
              worker_timeout_s: float = 60.0, connect_timeout_s: float = 10.0,
              fmu_build: str | None = None) -> BatchResult:
    """Run scenarios into a dataset folder (resumable). See the module docstring.

    Parameters
    ----------
    scenarios : the scenarios (`expand_grid` / `load_grid`: `cosim.scenario.Scenario`; a dict of
        parameters is normalised here, once).
    out_dir : the dataset folder (created).
    workers : parallel worker processes (default: CPU count); ignored with a scheduler.
    scheduler : Dask scheduler address ("tcp://host:port"), or a `distributed.Client`. The batch
        ships the FMUs to the workers (the bytes of ``GearRig.ssp``, scattered once, cached on each
        worker by GUID), so a worker needs only ``pip install 'gearte[cosim]'``, not the files.
    scenario : the scenario function, callable or "module:function" (default `simulate_rig`);
        "module:function" text is what travels best to other processes.
    fmu_dir : folder with the FMUs and GearRig.ssp (default: `cosim.fmus.resolve_fmu_dir`,
        the per-user cache of the FMU build, built on first use).
    fmu_build : the FMU build to run, one of `cosim.fmus.FMU_BUILDS` (default: the scenarios'
        `fmu_build`, the grid key, else, with `fmu_dir`, the build it holds, else
        `cosim.fmus.DEFAULT_FMU_BUILD`). The dataset records it (manifest and every file's meta
        ``fmu_build``); a dataset made with another build is one made with other FMUs: its
        scenarios are rerun, and another grid's are refused.
    progress : show a tqdm progress bar (done, failed, time left) on stderr.
    grid_text : the grid's TOML text, copied to `out_dir/grid.toml`.
    processes : False runs in this process, one scenario after another (debugging, doctests).
    worker_timeout_s : with a scheduler: how long to wait for a first worker before giving up.
    connect_timeout_s : with a scheduler address: how long to try to reach it.

    Raises
    ------
    ValueError
        Bad input, found before anything is written: an output folder that cannot be one, a bad
        scenario function, missing FMUs, an unreachable scheduler or one without workers.
    """
    from cosim.outpaths import check_output_dir

    t_start = time.perf_counter()
    scenarios = [Scenario.of(p) for p in scenarios]   # the one normalisation of a caller's dicts
    fmu_build = _batch_fmu_build(fmu_build, scenarios)
    out = check_output_dir(out_dir, "out")
    why = disk_space_problem(scenarios, out)
    if why:
        raise ValueError(why)
    json_faults = [p.id for p in scenarios if ds.fault_is_json(p.fault)]   # the native GearPair refuses them
    if fmu_build is None and fmu_dir is None and not os.environ.get("GEARTE_FMU_DIR"):
        fmu_build = _recorded_fmu_build(out)   # a resume with no build named keeps the dataset's
        if fmu_build is None and scenario in (None, DEFAULT_SCENARIO):
            fmu_build = _json_fault_build(json_faults)
    workers = int(workers or os.cpu_count() or 1)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if processes and scheduler is None:
        processes = spawn_main_check()   # before anything is written or started
    if isinstance(scenario, str):
        resolve_scenario(scenario)  # fail early on a bad "module:function"
    rig_scenario = scenario in (None, DEFAULT_SCENARIO)
    if rig_scenario:   # a bad GEARTE_TABLE_CACHE_MB (the workers' table-cache bound) fails every scenario
        with contextlib.suppress(ImportError):
            from gearte_physics.exact_step import table_cache_bound_from_env

            table_cache_bound_from_env()
        from cosim.rig_loop import resolve_loop

        resolve_loop()   # a bad GEARTE_RIG_LOOP (the workers' step loop) would fail every scenario too
    guid_dir, build = None, None
    if rig_scenario:
        from cosim.fmus import resolve_fmu_dir, resolved_fmu_build

        # ValueError naming the folder (or one of another build); the cache is built here
        guid_dir = resolve_fmu_dir(fmu_dir, build=fmu_build)
        build = resolved_fmu_build(guid_dir, fmu_dir)
        from cosim.fmus import json_fault_refusal

        why = json_fault_refusal(build, json_faults)
        if why:          # before anything is written: every one of them would fail at initialisation
            raise ValueError(why)
    elif fmu_dir is not None:
        from cosim.fmus import resolved_fmu_build

        guid_dir = Path(fmu_dir)
        with contextlib.suppress(ValueError):   # a scenario function's own FMUs, whatever they are
            build = resolved_fmu_build(guid_dir, fmu_dir)
    guids, sums = fmu_guids(guid_dir), fmu_checksums(guid_dir)
    fmu_arg = str(guid_dir) if guid_dir is not None else None
    client, own_client = (None, False) if scheduler is None else \
        _dask_client(scheduler, connect_timeout_s, worker_timeout_s)

    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / ds.SCENARIO_DIR).mkdir(exist_ok=True)
        lock = _lock(out)
    except BaseException:
        if own_client:
            client.close()
        raise
    try:
        old = None
        if (out / ds.MANIFEST_NAME).exists():
            try:
                old = ds.read_manifest(out)
            except ds.DatasetError as exc:   # never overwrite what the earlier runs recorded
                raise ValueError(f"out: {exc}; nothing was changed: repair it, or move it away to "
                                 f"rebuild the manifest from this grid's files") from None
        ds.remove_stale_tmp(out)
        ds.remove_stale_tmp(out / ds.SCENARIO_DIR)
        source = scenario_name(scenario)
        old_source = None if old is None else old.get("scenario", DEFAULT_SCENARIO)
        if old is not None and old_source != source:
            # one manifest describes one scenario function: never keep (or adopt) another's results
            ids = {p.id for p in scenarios}
            n_other = sum(e.get("id") not in ids for e in old.get("scenarios", []))
            if n_other:
                raise ValueError(f"out: dataset {out} holds {n_other} scenarios of another grid made by the "
                                 f"scenario function {old_source!r}, this batch runs {source!r}; write it "
                                 f"into a new folder")
            if old.get("scenarios"):
                logger.warning(f"the scenario function changed since the last run into {out} "
                               f"({old_source} -> {source}): rerunning every scenario")
            old = {**old, "scenarios": []}
        other = _other_entries(out, scenarios, old, guids, sums, build)
        entries, to_run, kept, changed = _plan(out, scenarios, old, guids,
                                               adopt=old_source in (None, source), sums=sums, build=build)
        if other_fmus(old, sums, guids, build) and old.get("scenarios"):
            was = other_build(old, build)
            why = f"the {was} FMUs then, the {build} FMUs now" if was else "other FMU checksums"
            logger.warning(f"the FMUs changed since the last run into {out} ({why}): rerunning every scenario")
        if changed:
            logger.warning(f"{len(changed)} done file(s) changed since they were written (their content "
                           f"differs from what the manifest's sha256 recorded), rerunning: {', '.join(changed)}")
        if other:
            logger.info(f"keeping the {len(other)} scenario(s) of earlier grids in {out} (merged)")
        manifest = ds.new_manifest(fmu_guids=guids, fmu_sha256=sums, fmu_build=build, scenario=source)
        if old is not None and old.get("created_utc"):
            manifest["created_utc"] = old["created_utc"]
        entries = other + entries
        manifest["scenarios"] = entries
        if grid_text is not None:
            _write_grid_text(out, grid_text)
        index = {e["id"]: i for i, e in enumerate(entries)}
        by_id = {p.id: p for p in scenarios}
        version = manifest["project_version"]

        def save():
            manifest["updated_utc"] = ds.utc_now()
            ds.write_manifest(out, manifest)

        save()
        bar = _progress(len(scenarios), kept, progress)
        n_failed = 0

        def record(res: dict[str, Any]) -> None:
            nonlocal n_failed
            i = index[res["id"]]
            p = by_id[res["id"]]
            if res["status"] == "done":
                sha = ds.write_scenario_bytes(out / ds.scenario_relpath(res["id"]), res["data"])
                entries[i] = ds.scenario_entry(p, "done", sha256=sha, wall_s=round(res["wall_s"], 3))
            else:
                n_failed += 1
                entries[i] = ds.scenario_entry(p, "failed", error=res["error"],
                                               wall_s=round(res.get("wall_s") or 0.0, 3))
            save()
            bar.set_postfix(done=sum(e["status"] == "done" for e in entries), failed=n_failed, refresh=False)
            bar.update(1)

        args = (scenario, fmu_arg, guids, version, build)
        try:
            if not to_run:
                pass
            elif client is not None:
                ssp = Path(fmu_arg) / "GearRig.ssp" if fmu_arg is not None else None
                _run_dask(to_run, args, client, record,
                          ship=ssp if ssp is not None and ssp.is_file() else None)
            elif not processes:
                for p in to_run:
                    record(run_scenario(p, *args))
            else:
                _run_processes(to_run, args, workers, record)
        finally:
            bar.close()
        n_done = sum(e["status"] == "done" for e in entries)
        return BatchResult(out, len(entries), n_done, n_failed, kept, entries,
                           time.perf_counter() - t_start)
    finally:
        lock.close()
        if own_client:
            client.close()


def _is_main_guard(test: ast.expr) -> bool:
    """Whether an `if` test is (or contains) ``__name__ == "__main__"``, in either order."""
    for node in ast.walk(test):
        if isinstance(node, ast.Compare) and len(node.ops) == 1 and isinstance(node.ops[0], ast.Eq):
            sides = [node.left, *node.comparators]
            if any(isinstance(x, ast.Name) and x.id == "__name__" for x in sides) and \
                    any(isinstance(x, ast.Constant) and x.value == "__main__" for x in sides):
                return True
    return False


def main_module_problem() -> tuple[str, str] | None:
    """Why worker processes started with the spawn method would fail or re-run the caller: each
    spawned worker re-imports the main module (the script, ``python -m`` module) before it runs a
    scenario. Returns ``("stdin", path)`` when that module is not a file a worker can read (a script
    piped to ``python -``: every worker would die), ``("unguarded", path:line)`` when this call comes
    from the module's top level outside ``if __name__ == "__main__":`` (every worker would re-run the
    script, batch included, and die), None when spawning is safe (a guarded script, a REPL,
    ``python -c``, a notebook, a console script such as ``gear-cosim``)."""
    import multiprocessing.process

    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if main is None or path is None:
        return None                     # nothing of the main module is re-imported
    full = Path(path) if os.path.isabs(path) else \
        Path(multiprocessing.process.ORIGINAL_DIR or os.getcwd()) / path
    if getattr(getattr(main, "__spec__", None), "name", None) is None and not full.is_file():
        return "stdin", str(path)
    frame = sys._getframe(1)
    while frame is not None and not (frame.f_code.co_name == "<module>"
                                     and frame.f_globals.get("__name__") == "__main__"):
        frame = frame.f_back
    if frame is None:
        return None                     # not called while the main module's top level runs
    try:
        tree = ast.parse(full.read_text(encoding="utf-8"))
    except (OSError, SyntaxError, ValueError):
        return None
    line = frame.f_lineno
    if any(isinstance(node, ast.If) and _is_main_guard(node.test) and node.lineno <= line <= node.end_lineno
           for node in tree.body):
        return None
    return "unguarded", f"{path}:{line}"


def spawn_main_check() -> bool:
    """True when worker processes can be spawned (`main_module_problem`); False, with a warning, when
    the main module was read from stdin (the scenarios then run in this process, one after another);
    a ValueError naming the script and line when it calls the batch outside its main guard."""
    problem = main_module_problem()
    if problem is None:
        return True
    kind, where = problem
    if kind == "stdin":
        logger.warning(f"the main module ({where}) is not a file that worker processes can re-import "
                       f"(a script read from stdin): running the scenarios in this process, one after "
                       f"another; save the script to a file (with an `if __name__ == \"__main__\":` "
                       f"guard) to use worker processes")
        return False
    raise ValueError(f"run_batch called at {where} outside `if __name__ == \"__main__\":`: every worker "
                     f"process (started with spawn) would re-run the script; put the call under that "
                     f"guard, or pass processes=False to run in this process")


def _progress(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc="scenarios", unit="scn", file=sys.stderr,
                disable=not enabled, dynamic_ncols=True,
                bar_format="{desc}: {n_fmt}/{total_fmt} |{bar}| {elapsed}<{remaining} left{postfix}",
                postfix={"done": initial, "failed": 0})


#: hand scenarios to the worker process that already built their GearPair model (see `_Affinity`)
AFFINITY = True


def model_key(p: Scenario) -> tuple:
    """What a GearPair model (and its transition tables, seconds to build) depends on in a scenario:
    preset, fault, step and the assembly's eccentricities (drawn from the seed only when
    ``assembly_runout_um`` > 0). Speed, load and the sensors' seed do not change the model."""
    runout = p.assembly_runout_um or 0.0
    return (p.preset, p.fault, p.step_s, runout, p.seed if runout else None)


class _Affinity:
    """Which scenario a worker process gets next: one whose model it built already (the FMU keeps a
    few models per process), else one whose model no other worker holds, else the largest group
    left. Keeps each model built once per batch, not once per worker, so 2 workers do the table work
    of one."""

    def __init__(self, to_run: list[dict], enabled: bool = True):
        self.enabled = enabled
        self.groups: dict[tuple, list[dict]] = {}
        for p in to_run:
            self.groups.setdefault(model_key(p), []).append(p)
        self.held: dict[int | None, list[tuple]] = {}   # worker pid -> model keys, most recent last
        self.busy: dict[tuple, int] = {}                # model key -> workers running it now
        self._order = list(to_run)

    def __len__(self) -> int:
        return sum(len(g) for g in self.groups.values())

    def _take(self, key: tuple) -> dict:
        p = self.groups[key].pop(0)
        if not self.groups[key]:
            del self.groups[key]
        self.busy[key] = self.busy.get(key, 0) + 1
        self._order.remove(p)
        return p

    def next_for(self, pid: int | None) -> dict | None:
        if not self.groups:
            return None
        if not self.enabled:
            return self._take(model_key(self._order[0]))
        mine = self.held.get(pid, [])
        for key in reversed(mine):
            if key in self.groups:
                return self._take(key)
        elsewhere = {k for pid_, ks in self.held.items() if pid_ != pid for k in ks} | set(self.busy)
        free = [k for k in self.groups if k not in elsewhere]
        pool = free or list(self.groups)
        return self._take(max(pool, key=lambda k: len(self.groups[k])))

    def put_back(self, p: dict) -> None:
        """Undo `next_for` for a scenario that could not be submitted (a broken pool)."""
        key = model_key(p)
        self.groups.setdefault(key, []).insert(0, p)
        self._order.insert(0, p)
        self.busy[key] = self.busy.get(key, 1) - 1
        if self.busy[key] <= 0:
            del self.busy[key]

    def done(self, p: dict, pid: int | None) -> None:
        key = model_key(p)
        self.busy[key] = self.busy.get(key, 1) - 1
        if self.busy[key] <= 0:
            del self.busy[key]
        held = self.held.setdefault(pid, [])
        if key in held:
            held.remove(key)
        held.append(key)
        del held[:-4]   # the FMU keeps the last four models of a process


def _run_processes(to_run: list[dict], args: tuple, workers: int, record: Callable) -> None:
    """Process pool (spawn). At most one scenario per worker is in flight, so the worker that just
    finished takes the next one, chosen by `_Affinity`. A scenario whose worker died is rerun alone;
    if it kills its own worker again it is recorded as failed."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    suspects: list[dict] = []
    plan = _Affinity(to_run, enabled=AFFINITY)
    n_workers = min(workers, len(to_run))
    with ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx,
                             initializer=_watch_parent, initargs=(os.getpid(),)) as ex:
        futs: dict = {}
        broken = False

        def submit(pid):
            nonlocal broken
            p = plan.next_for(pid)
            if p is None:
                return
            try:
                futs[ex.submit(run_scenario, p, *args)] = p
            except BrokenProcessPool:  # another worker died meanwhile: run it after the isolation
                plan.put_back(p)
                broken = True

        for _ in range(n_workers):
            submit(None)
        pending = set(futs)
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    p = futs.pop(fut)
                    pid = None
                    try:
                        res = fut.result()
                        pid = res.get("pid")
                        record(res)
                    except BrokenProcessPool:
                        suspects.append(p)
                    plan.done(p, pid)
                    if not suspects and not broken:
                        submit(pid)
                pending = set(futs)
        except BaseException as exc:
            procs = list((getattr(ex, "_processes", None) or {}).values())
            ex.shutdown(wait=False, cancel_futures=True)
            if isinstance(exc, KeyboardInterrupt):  # Ctrl-C: do not wait for the scenarios in flight
                for proc in procs:
                    with contextlib.suppress(Exception):
                        proc.terminate()
            raise
    # the pool broke (a worker died): the suspects one per fresh process, then the rest in a new pool
    rest = [plan.next_for(None) for _ in range(len(plan))]
    for p in suspects:  # isolate: one fresh worker per scenario
        with ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=_watch_parent,
                                 initargs=(os.getpid(),)) as ex:
            try:
                record(ex.submit(run_scenario, p, *args).result())
            except BrokenProcessPool as exc:
                record({"id": p.id, "status": "failed", "wall_s": None,
                        "error": f"WorkerDied: the worker process running this scenario died ({exc})"})
    if rest:
        _run_processes(rest, args, workers, record)


def check_scheduler_address(scheduler: str) -> None:
    """A ValueError in one line for a malformed Dask scheduler address (``tcp://HOST:PORT`` with a
    port 1-65535); nothing is contacted. A malformed address would fail inside ``Client()``, whose
    half-built object then prints an "Exception ignored in Client.__del__" traceback at exit."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        kind, where = parse_address(str(scheduler))
        if kind in ("tcp", "tls"):
            host, port = parse_host_port(where)
            if not host or not 0 < int(port) < 65536:
                raise ValueError(f"host and port 1-65535 needed, got {where!r}")
    except (ValueError, TypeError) as exc:
        raise ValueError(f"--scheduler must be an address like tcp://HOST:PORT, got {scheduler!r} "
                         f"({exc})") from None


def _dask_client(scheduler: Any, connect_timeout_s: float, worker_timeout_s: float):
    """(client, owned): a connected `distributed.Client` with at least one worker, or a ValueError
    in one line (unreachable scheduler, or no worker within `worker_timeout_s`): never a hang."""
    from distributed import Client

    if isinstance(scheduler, Client):
        client, own = scheduler, False
    else:
        check_scheduler_address(scheduler)
        try:
            client = Client(scheduler, timeout=connect_timeout_s, set_as_default=False)
        except Exception as exc:  # OSError "Timed out trying to connect", bad address ...
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ValueError(f"scheduler {scheduler} is unreachable ({first[:160]}); start it with "
                             f"`dask scheduler` or check the address") from None
        own = True
    try:
        client.wait_for_workers(1, timeout=worker_timeout_s)
    except Exception:
        if own:
            client.close()
        raise ValueError(f"scheduler {scheduler if own else client.scheduler.address} has no worker after "
                         f"{worker_timeout_s:g} s; start one with `dask worker <address>`") from None
    return client, own


#: {key: folder} of the FMUs shipped to this (worker) process
_SHIPPED: dict[str, str] = {}


def shipped_fmu_dir(key: str, ssp_bytes: bytes) -> str:
    """On a worker: the folder holding the shipped ``GearRig.ssp``, written once per key (the FMUs'
    GUIDs and the SSP's sha256) into ``<cache>/fmu-shipped/<key>/`` (`cosim.fmus.cache_root`)."""
    folder = _SHIPPED.get(key)
    if folder is not None:
        return folder
    from cosim.fmus import cache_root

    target = cache_root() / "fmu-shipped" / key
    ssp = target / "GearRig.ssp"
    if not ssp.is_file():
        ds.atomic_write_bytes(ssp, ssp_bytes)
    _SHIPPED[key] = str(target)
    return str(target)


def run_scenario_shipped(params: Scenario | dict[str, Any], scenario, shipped: tuple[str, bytes],
                         fmu_guids: dict[str, str] | None = None,
                         project_version: str | None = None, fmu_build: str | None = None) -> dict[str, Any]:
    """`run_scenario` on a worker that has no FMUs of its own: ``shipped`` = (key, SSP bytes)."""
    try:
        fmu_dir = shipped_fmu_dir(*shipped)
    except Exception as exc:  # a full disk on the worker ...
        return {"id": Scenario.of(params).id, "status": "failed", "data": None,
                "sha256": None, "error": f"{type(exc).__name__}: cannot store the shipped FMUs ({exc})",
                "wall_s": 0.0}
    return run_scenario(params, scenario, fmu_dir, fmu_guids, project_version, fmu_build)


def _run_dask(to_run: list[dict], args: tuple, client: Any, record: Callable,
              ship: Path | None = None) -> None:
    """Run on a Dask cluster. With `ship` (the GearRig.ssp path), its bytes are scattered to every
    worker once and each task reads them from the worker's memory, so workers need no FMU files."""
    import hashlib

    from distributed import as_completed

    scenario, fmu_arg, guids, version, build = args
    if ship is not None:
        data = ship.read_bytes()
        key = f"{guids.get('GearPair', 'rig')}-{hashlib.sha256(data).hexdigest()[:12]}"
        shipped = client.scatter((key, data), broadcast=True, hash=False)

        def submit(p):
            return client.submit(run_scenario_shipped, p, scenario, shipped, guids, version, build, pure=False,
                                 key=f"gearte-{p.id}-{os.getpid()}-{time.time_ns()}")
    else:
        def submit(p):
            return client.submit(run_scenario, p, *args, pure=False,
                                 key=f"gearte-{p.id}-{os.getpid()}-{time.time_ns()}")
    futs = {submit(p): p for p in to_run}
    for fut in as_completed(list(futs), loop=client.loop):
        p = futs[fut]
        try:
            res = fut.result()
        except Exception as exc:  # KilledWorker, lost connection ...
            res = {"id": p.id, "status": "failed", "wall_s": None,
                   "error": f"{type(exc).__name__}: {exc}"}
        record(res)
        fut.release()
