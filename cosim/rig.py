"""The paper's test rig in co-simulation: ``simulate_rig`` runs ``GearRig.ssp`` in the project's master.

Topology, connections and bound values come from the SSD inside ``GearRig.ssp`` (see `cosim.ssp`);
this module only changes the values of a run (preset, fault, speed, load, GearPair overrides) and
names the recorded channels. Coupling: Gauss-Seidel in the order motor, brake, gear (see
`cosim.master`).

Start at speed: the gear starts at ``omega_in_start`` = the set speed, in static equilibrium under
the load (GearPair computes its static deflection from the input torques present when it leaves
initialisation), the motor delivers ``tau_start_Nm`` = load x Z1/Z2 with its integrator preloaded,
and the brake holds its setpoint. The settle time then lets the speed loop absorb the remaining
transient (mesh losses, the first mesh-stiffness changes) before recording starts.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from cosim import master as _master
from cosim.limits import range_text, within_limits
from cosim.ssp import RIG_RESIDUAL_DRAG_NM, SSP_NAME, Value, default_rig_parameters, extract_ssp


#: the GearPair outputs recorded by default (the contract's names), at the communication rate
GEAR_OUTPUTS = ("omega_in", "omega_out", "theta_in", "theta_out", "TE", "DTE", "TE_angle",
                "x_p", "y_p", "x_g", "y_g", "ax_p", "ay_p", "ax_g", "ay_g", "k_mesh", "F_mesh")
#: GearPair outputs recorded by default when the FMU has them (the current GearPair: housing
#: accelerometer, contact state, body angles, bearing forces; docs/fmu.md)
OPTIONAL_GEAR_OUTPUTS = ("a_housing", "contact", "theta_p", "theta_g", "omega_p", "omega_g",
                         "F_bx_p", "F_by_p", "F_bx_g", "F_by_g")
#: SSD values of an ideal drive and load: no servo cogging or current-loop harmonics, no brake
#: ripple (``drive_ripple=False``; the paper's simulation, Table 5, has a constant input)
IDEAL_DRIVE: dict[str, float] = {"motor.cogging_Nm": 0.0, "motor.ripple_e1_Nm": 0.0, "motor.ripple_e2_Nm": 0.0,
                                 "motor.ripple_e6_Nm": 0.0, "brake.ripple_1x_frac": 0.0,
                                 "brake.ripple_2x_frac": 0.0}
#: extra channels: the torques the gear was driven with over each step
TORQUE_CHANNELS = {"tau_in": "motor.tau", "tau_load": "brake.tau"}


class RigSimulationError(RuntimeError):
    """The rig's co-simulation failed (an FMU returned an error status)."""


def default_fmu_dir() -> Path:
    """``$GEARTE_FMU_DIR`` if set, else this version's per-user cache, built on first use
    (:func:`cosim.fmus.resolve_fmu_dir`)."""
    from cosim.fmus import resolve_fmu_dir

    return resolve_fmu_dir(None)


def rig_ssp_path(fmu_dir: os.PathLike | str | None = None) -> Path:
    """Path of ``GearRig.ssp`` in ``fmu_dir`` (default: :func:`default_fmu_dir`); a ValueError naming
    the folder if a given one holds none."""
    from cosim.fmus import resolve_fmu_dir

    return resolve_fmu_dir(fmu_dir) / SSP_NAME


def rig_parameters(preset: str = "rig", fault: str = "healthy", speed_rpm: float = 600.0,
                   load_Nm: float = 0.0, residual_drag_Nm: float | None = None,
                   drive_ripple: bool = True, **gear_overrides: Value) -> dict[str, Value]:
    """SSD values for one rig run (``"component.variable"`` keys); extra keywords go to GearPair.

    ``residual_drag_Nm`` None: the rig's assumed drag (`cosim.ssp.RIG_RESIDUAL_DRAG_NM`).
    ``drive_ripple`` False: an ideal drive and load (`IDEAL_DRIVE`); True keeps the servo's and the
    brake's torque ripple at their physics modules' defaults."""
    values = default_rig_parameters(preset, fault, speed_rpm, load_Nm,
                                    residual_drag_Nm=RIG_RESIDUAL_DRAG_NM if residual_drag_Nm is None
                                    else float(residual_drag_Nm))
    if not drive_ripple:
        values.update(IDEAL_DRIVE)
    for k, v in gear_overrides.items():
        values[f"gear.{k}"] = v
    return values


def _check_words(preset: str, fault: str) -> None:
    """Refuse an unknown preset or fault word (or a bad ``GEARTE_TABLE_CACHE_MB``) here, with the
    physics package's own message (a JSON fault as `cosim.limits.fault_json_problem` tells it)."""
    try:
        from gearte_physics.exact_step import table_cache_bound_from_env
        from gearte_physics.faults import parse_fault
        from gearte_physics.presets import get_preset
    except ImportError:  # pragma: no cover - the FMU then reports it
        return
    from cosim.limits import fault_number_problem

    get_preset(preset)
    why = fault_number_problem(fault, "fault", preset)   # JSON: the value's place and range, in mm
    if why:
        raise ValueError(why)
    parse_fault(fault, preset=preset)
    table_cache_bound_from_env()   # a bad GEARTE_TABLE_CACHE_MB, refused before the FMUs start


def simulate_rig(preset: str = "rig", fault: str = "healthy", speed_rpm: float = 600.0,
                 load_Nm: float = 0.0, duration_s: float = 1.0, settle_s: float = 0.2,
                 step_s: float = 1e-4, fmu_dir: os.PathLike | str | None = None,
                 record: Sequence[str] | None = None, residual_drag_Nm: float | None = None,
                 drive_ripple: bool = True, scatter_values: dict[str, Value] | None = None,
                 **gear_overrides: Value) -> dict[str, np.ndarray]:
    """Run the rig and return its channels at the communication rate, settle time dropped.

    Parameters
    ----------
    preset, fault : str
        GearPair parameters (e.g. ``"rig"``; ``"healthy"``, ``"crack"``, ``"pitting"``, ...).
    speed_rpm : float
        Motor speed setpoint at the input shaft, rpm (> 0). Default 600.
    load_Nm : float
        Brake torque on the output shaft, N·m (>= 0). Default 0.
    duration_s : float
        Recorded duration, s. The record has ``round(duration_s / step_s)`` samples.
    settle_s : float
        Simulated time run first and dropped, s (>= 0). Default 0.2.
    step_s : float
        Communication step, s. Default 1e-4 (10 kHz samples).
    fmu_dir : path, optional
        Folder holding ``GearRig.ssp`` (default ``$GEARTE_FMU_DIR``, else the per-user cache,
        built on first use: `cosim.fmus`).
    record : sequence of str, optional
        Channels to return: GearPair output names, ``"tau_in"``, ``"tau_load"``, or any
        ``"component.variable"``. Default: `GEAR_OUTPUTS`, those of `OPTIONAL_GEAR_OUTPUTS` the
        GearPair FMU has (e.g. ``a_housing``), plus ``tau_in`` and ``tau_load``.
    residual_drag_Nm : float, optional
        Brake drag at zero excitation, N·m (>= 0), added to ``load_Nm``; default the rig's assumed
        `cosim.ssp.RIG_RESIDUAL_DRAG_NM` (0.3 N·m).
    drive_ripple : bool, default True
        The servo's cogging and current-loop ripple and the brake's ripple (False: ideal, constant).
    scatter_values : dict, optional
        Values of the motor's and the brake's run-to-run fluctuation (``"motor.wander_*"``,
        ``"brake.fluctuation_*"``: `cosim.scatter.fmu_values`); default none.
    **gear_overrides
        Further GearPair parameters (``mu=0.05``, ``zeta_mesh=0.1``, ...).

    Returns
    -------
    dict of str to numpy.ndarray
        ``"time_s"`` (s since the end of the settle time) and one float64 array per channel.

    Raises
    ------
    ValueError
        A value out of range (the message names it).
    RigSimulationError
        An FMU returned an error status (the message names the FMU, the time and its log).

    Example
    -------
    >>> out = simulate_rig(fault="crack", load_Nm=10.0, duration_s=0.1)   # doctest: +SKIP
    >>> out["TE"].shape
    (1000,)
    """
    for name, value, ok, rule in (("duration_s", duration_s, duration_s > 0, "> 0"),
                                  ("settle_s", settle_s, settle_s >= 0, ">= 0"),
                                  ("step_s", step_s, within_limits("step_s", step_s), range_text("step_s"))):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
            raise ValueError(f"{name} must be {rule}, got {value}")
    if int(round(duration_s / step_s)) < 1:
        raise ValueError(f"duration_s must be at least one step ({step_s} s), got {duration_s}")
    _check_words(preset, fault)
    topology, fmus = extract_ssp(rig_ssp_path(fmu_dir))
    values = rig_parameters(preset, fault, speed_rpm, load_Nm, residual_drag_Nm, drive_ripple, **gear_overrides)
    for key, v in (scatter_values or {}).items():
        if not key.startswith(("motor.", "brake.")):
            raise ValueError(f"scatter_values keys must be 'motor.<variable>' or 'brake.<variable>', got {key!r}")
        values[key] = v

    if record is None:
        gear = topology.component("gear")
        have = {c.name for c in gear.connectors}
        if "gear" in fmus:
            from cosim.fmus import fmu_parameter_names   # the one reader of a modelDescription's names

            have |= fmu_parameter_names(fmus["gear"])
        record = (list(GEAR_OUTPUTS) + [o for o in OPTIONAL_GEAR_OUTPUTS if o in have]
                  + list(TORQUE_CHANNELS))
    names = {}
    for ch in record:
        if ch in TORQUE_CHANNELS:
            names[TORQUE_CHANNELS[ch]] = ch
        elif "." in ch:
            names[ch] = ch
        else:
            names[f"gear.{ch}"] = ch
    try:
        out = _master.simulate(topology, fmus, duration_s=duration_s, settle_s=settle_s,
                               record=list(names), parameters=values, step_s=step_s)
    except _master.FMUStepError as exc:
        raise RigSimulationError(
            f"rig run (preset={preset!r}, fault={fault!r}, speed_rpm={speed_rpm}, load_Nm={load_Nm}) "
            f"failed: {exc}") from exc
    result = {"time_s": out.pop("time_s")}
    for key, ch in names.items():
        result[ch] = out[key]
    return result
