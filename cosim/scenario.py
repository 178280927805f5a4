"""One scenario of a batch or an import as one typed, immutable value: :class:`Scenario`.

A scenario is normalised once, where it enters gearte (grid expansion `cosim.batch.expand_grid`,
a caller's dict given to `cosim.batch.run_batch`, an imported recording `cosim.measured`), by
:meth:`Scenario.from_params`; the batch, its worker processes and the dataset writer then share that
value and never normalise it again.

Its identity is the dataset's: :attr:`Scenario.id` is `cosim.dataset.scenario_id` of its parameters,
and two scenarios are equal when their :meth:`Scenario.params` (the manifest entry's ``params``, the
scenario file's ``meta_json.params``) are equal, the comparison a resume or a merge makes. A
scenario also reads as a read-only mapping of those parameters (``s["seed"]``, ``s.get("housing")``,
``{**s}``), and equals the dict of them.

Standard library only (like `cosim.dataset`).

Example
-------
>>> from cosim.scenario import Scenario
>>> s = Scenario.from_params({"preset": "rig", "fault": "crack:30", "speed_rpm": 600, "load_Nm": 10,
...                           "duration_s": 2, "seed": 0})
>>> s.fault_class, s.severity_pct, s.id
('crack', 30.0, 'rig-crack30-600rpm-10Nm-2s-seed0')
>>> s == s.params() and s.replace(seed=1).id
'rig-crack30-600rpm-10Nm-2s-seed1'
"""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Iterator

from cosim import dataset as ds

REQUIRED = ("preset", "fault", "speed_rpm", "load_Nm", "duration_s", "seed")
"""The parameters every scenario names (the others have defaults: `cosim.dataset`)."""


@dataclass(frozen=True, eq=False)
class Scenario(Mapping):
    """A scenario's canonical parameters (the meaning of each: `cosim.dataset.normalise_params`).

    Build it with :meth:`from_params`. Fields a measured recording (preset
    `cosim.dataset.MEASURED_PRESET`) does not have (`cosim.dataset.SIMULATOR_PARAMS`) are None; the
    tip relief fields are None where the scenario's params leave them out (no relief, or that key at
    its default); `scatter` and `housing` are the grid's ``[scatter]`` / ``[housing]`` tables as
    sorted (key, value) pairs, empty when not given.

    `fmu_build` is a run setting, not a parameter: the FMU build the grid asks for (grid key
    ``fmu_build``, one of `cosim.fmus.FMU_BUILDS`; None: not said). It is not in :meth:`params`, the
    id or the comparison: a dataset records its build once (manifest and scenario files' meta
    ``fmu_build``), and a resume or merge with another build is one with other FMUs.
    """

    preset: str
    fault: str
    fault_class: str
    severity_pct: float | None
    speed_rpm: float            # rpm, input shaft
    load_Nm: float              # N·m, brake on the output shaft
    duration_s: float           # s, recorded
    seed: int
    settle_s: float | None      # s, run first and dropped
    step_s: float               # s, communication step
    encoder_ppr: int            # pulses per revolution
    assembly_runout_um: float | None
    encoder_errors: bool | None
    drive_ripple: bool | None
    run_scatter: bool | None
    residual_drag_Nm: float | None
    accuracy_grade: int | None
    pinion_specimen: int
    gear_specimen: int
    mounting: int
    tip_relief_um: float | None = None          # µm, both gears
    tip_relief_length_mm: float | None = None   # mm, 0 = long relief
    tip_relief_shape: str | None = None
    baseline_of: str | None = None
    scatter: tuple[tuple[str, float], ...] = ()
    housing: tuple[tuple[str, float | str], ...] = ()
    fmu_build: str | None = None

    # ---- construction: the one normalisation -------------------------------------------------

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> "Scenario":
        """Validate and normalise scenario parameters (a grid's crossed values, a caller's dict, an
        imported recording's): types fixed, label and severity added, defaults filled in. A ValueError
        names what is wrong (a missing key, a fault text that is not one). A Scenario is returned as
        it is."""
        if isinstance(params, Scenario):
            return params
        missing = [k for k in REQUIRED if k not in params]
        if missing:
            raise ValueError(f"params must contain {', '.join(missing)}")
        fault = str(params["fault"]).strip()
        v: dict[str, Any] = {
            "preset": str(params["preset"]),
            "fault": fault,
            "fault_class": ds.fault_class(fault),
            "severity_pct": ds.fault_severity_pct(fault),
            "speed_rpm": float(params["speed_rpm"]),
            "load_Nm": float(params["load_Nm"]),
            "duration_s": float(params["duration_s"]),
            "seed": int(params["seed"]),
            "settle_s": float(params.get("settle_s", ds.DEFAULT_SETTLE_S)),
            "step_s": float(params.get("step_s", ds.DEFAULT_STEP_S)),
            "encoder_ppr": int(params.get("encoder_ppr", ds.DEFAULT_ENCODER_PPR)),
            "assembly_runout_um": float(params.get("assembly_runout_um", ds.DEFAULT_ASSEMBLY_RUNOUT_UM)),
            "encoder_errors": bool(params.get("encoder_errors", ds.DEFAULT_ENCODER_ERRORS)),
            "drive_ripple": bool(params.get("drive_ripple", ds.DEFAULT_DRIVE_RIPPLE)),
            "run_scatter": bool(params.get("run_scatter", ds.DEFAULT_RUN_SCATTER)),
            "residual_drag_Nm": float(params.get("residual_drag_Nm", ds.default_residual_drag_Nm())),
        }
        if float(params.get("tip_relief_um", 0.0)) != 0.0:   # only with relief: unmodified gears' params
            for k, d in ds.RELIEF_PARAMS.items():             # stay as they were (length, shape mean nothing)
                x = params.get(k, d)
                if x != d:
                    v[k] = str(x) if isinstance(d, str) else float(x)
        for k, d in ds.SPECIMEN_PARAMS.items():
            v[k] = int(params.get(k, d))
        if v["preset"] == ds.MEASURED_PRESET:   # a real rig's recording: no simulator settings
            for k in ds.SIMULATOR_PARAMS:
                v[k] = None
        if params.get("baseline_of"):   # only when set: older datasets' params stay as they were
            v["baseline_of"] = str(params["baseline_of"])
        if params.get("scatter"):       # the grid's [scatter] overrides of `cosim.scatter.RunScatter`
            v["scatter"] = tuple((str(k), float(x)) for k, x in sorted(dict(params["scatter"]).items()))
        if params.get("housing"):       # the grid's [housing] table (modes, coupling, sensor)
            v["housing"] = tuple((str(k), (x if isinstance(x, str) else float(x)))
                                 for k, x in sorted(dict(params["housing"]).items()))
        if params.get("fmu_build") is not None:   # a run setting of the grid, not a parameter
            from cosim.fmus import check_fmu_build

            v["fmu_build"] = check_fmu_build(params["fmu_build"])
        return cls(**v)

    of = from_params
    """`Scenario.of(x)`: `x` itself when it is a Scenario, else :meth:`from_params` of it."""

    def replace(self, **changes: Any) -> "Scenario":
        """This scenario with some parameters changed, normalised again (a new fault gets its label);
        ``baseline_of=None`` removes the baseline."""
        p = {"fmu_build": self.fmu_build, **self.params(), **changes}
        if changes.get("baseline_of", "") is None:
            p.pop("baseline_of")
        return Scenario.from_params(p)

    # ---- what the dataset writer stores ---------------------------------------------------------

    @functools.cached_property
    def _params(self) -> dict[str, Any]:
        measured = self.preset == ds.MEASURED_PRESET
        out: dict[str, Any] = {"preset": self.preset, "fault": self.fault, "fault_class": self.fault_class,
                               "severity_pct": self.severity_pct, "speed_rpm": self.speed_rpm,
                               "load_Nm": self.load_Nm, "duration_s": self.duration_s, "seed": self.seed}
        for k in ("settle_s", "step_s", "encoder_ppr", "assembly_runout_um", "encoder_errors", "drive_ripple",
                  "run_scatter", "residual_drag_Nm"):
            if not (measured and k in ds.SIMULATOR_PARAMS):
                out[k] = getattr(self, k)
        for k in ds.RELIEF_PARAMS:
            if getattr(self, k) is not None:
                out[k] = getattr(self, k)
        for k in ds.SPECIMEN_PARAMS:
            if not (measured and k in ds.SIMULATOR_PARAMS):
                out[k] = getattr(self, k)
        if self.baseline_of:
            out["baseline_of"] = self.baseline_of
        if self.scatter:
            out["scatter"] = dict(self.scatter)
        if self.housing:
            out["housing"] = dict(self.housing)
        return out

    def params(self) -> dict[str, Any]:
        """The canonical parameters as a new dict: the manifest entry's ``params`` and the scenario
        file's ``meta_json.params`` (`cosim.dataset.normalise_params` gives the same)."""
        return {k: (dict(x) if isinstance(x, dict) else x) for k, x in self._params.items()}

    def to_json(self) -> str:
        """:meth:`params` as JSON text (sorted keys, as the scenario file stores its meta)."""
        return json.dumps(self._params, sort_keys=True, allow_nan=False)

    @functools.cached_property
    def id(self) -> str:
        """The scenario id (`cosim.dataset.scenario_id`): its file name and its key in the manifest."""
        return ds.scenario_id(self._params)

    # ---- identity: the resume/merge comparison -------------------------------------------------

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Scenario):
            return self._params == other._params
        if isinstance(other, Mapping):
            return self._params == dict(other)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self.id)

    # ---- read-only mapping of params() ---------------------------------------------------------

    def __getitem__(self, key: str) -> Any:
        x = self._params[key]
        return dict(x) if isinstance(x, dict) else x

    def __iter__(self) -> Iterator[str]:
        return iter(self._params)

    def __len__(self) -> int:
        return len(self._params)

    def __repr__(self) -> str:
        return f"Scenario({self.id})"

    def __reduce__(self):   # pickled (to worker processes, Dask) as its fields, not its caches
        return (_rebuild, (tuple((f.name, getattr(self, f.name)) for f in dataclasses.fields(self)),))


def _rebuild(fields: tuple) -> Scenario:
    return Scenario(**dict(fields))


def as_scenarios(scenarios) -> list[Scenario]:
    """Each of `scenarios` as a Scenario (normalised where it is not one yet)."""
    return [Scenario.from_params(p) for p in scenarios]


__all__ = ["Scenario", "REQUIRED", "as_scenarios"]
