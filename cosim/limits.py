"""The allowed range of each rig input and the one-line refusals naming the option that gave it.

:data:`LIMITS` is the one table of the batch grid's numeric keys (docs/batch.md); `gear-cosim simulate`
and the demo check their options against it. The refusals (`limit_problem`, `fault_problem`,
`rig_limit_problem`) return the message instead of raising, told in the caller's terms (a grid key such
as ``load_Nm`` or an option such as ``--load-nm``). Light on purpose: the standard library and
`cosim.ssp` only, the fault model imported when a fault is checked, so a command can check its options
before it imports what runs (`cosim.batch` takes ~0.3 s).

Example
-------
>>> limit_problem("step_s", 0.01, "--step")
"--step must be in [1e-06, 0.001] s (the rig's coupling diverges at larger steps), got 0.01"
>>> fault_problem("crack:150", "rig", "--fault")
"--fault 'crack:150': crack level must be in (0, 100] %, got 150.0"
"""

from __future__ import annotations

import math

from cosim.ssp import RIG_STEP_LIMIT_REASON, RIG_STEP_RANGE_S

# allowed ranges: (low, high, low inclusive, high inclusive, unit text)
LIMITS: dict[str, tuple[float, float, bool, bool, str]] = {
    "speed_rpm": (0.0, 6000.0, False, True, "rpm"),
    "load_Nm": (0.0, 1000.0, True, True, "N·m"),
    "duration_s": (0.0, 3600.0, False, True, "s"),
    "settle_s": (0.0, 60.0, True, True, "s"),
    "step_s": (*RIG_STEP_RANGE_S, True, True, "s"),
    "assembly_runout_um": (0.0, 100.0, True, True, "µm"),
    "residual_drag_Nm": (0.0, 50.0, True, True, "N·m"),
    "tip_relief_um": (0.0, 100.0, True, True, "µm"),         # gearte_physics.tip_relief.MAX_RELIEF_M
    "tip_relief_length_mm": (0.0, 500.0, True, True, "mm"),  # and at most the preset's active path
}

#: why a range of :data:`LIMITS` is what it is, where the bound is physics rather than a guard against typos
LIMIT_REASONS: dict[str, str] = {"step_s": RIG_STEP_LIMIT_REASON}


def range_text(key: str) -> str:
    """The range of `key` as a refusal states it: ``in [1e-06, 0.001] s (<reason>)``."""
    lo, hi, lo_in, hi_in, unit = LIMITS[key]
    reason = f" ({LIMIT_REASONS[key]})" if key in LIMIT_REASONS else ""
    return f"in {'[' if lo_in else '('}{lo:g}, {hi:g}{']' if hi_in else ')'} {unit}{reason}"


def within_limits(key: str, x: float) -> bool:
    """True when `x` is finite and in the range :data:`LIMITS` gives `key`."""
    lo, hi, lo_in, hi_in, _ = LIMITS[key]
    return math.isfinite(x) and (x >= lo if lo_in else x > lo) and (x <= hi if hi_in else x < hi)


def limit_problem(key: str, x: float, name: str) -> str | None:
    """Why `x` is not a value of `key` (None if it is): the range of :data:`LIMITS`, the value named
    `name` (a CLI's option, e.g. ``--speed-rpm`` for ``speed_rpm``) and shown with every digit it needs."""
    if within_limits(key, x):
        return None
    short = f"{x:g}"
    shown = short if float(short) == x or not math.isfinite(x) else repr(float(x))
    return f"{name} must be {range_text(key)}, got {shown}"


def rig_limit_problem(preset: str, speed_rpm: float, load_Nm: float, names: dict[str, str]) -> str | None:
    """Why the rig cannot run `preset` at this speed and load (None if it can): the brake's rating and
    the servo's torque limit at the preset's ratio (`cosim.ssp.default_rig_parameters`), the grid key
    the message starts with (``load_Nm``) told as `names` gives it (``{"load_Nm": "--load-nm"}``)."""
    from cosim.outpaths import told_as_option
    from cosim.ssp import default_rig_parameters

    try:
        default_rig_parameters(preset, "healthy", speed_rpm, load_Nm)
    except ValueError as exc:
        return told_as_option(str(exc), names)
    return None


def fault_problem(fault: str, preset: str, name: str) -> str | None:
    """Why `fault` (the fault text or JSON) cannot be built on `preset` (None if it can), named `name`
    (a CLI's option): `gearte_physics.faults.parse_fault`'s message, which names its own terms (the crack
    level, the tooth), told as the option's."""
    from gearte_physics.faults import parse_fault

    try:
        parse_fault(fault, preset=preset)
    except ValueError as exc:
        msg = str(exc)
        return name + msg[len("fault"):] if msg.startswith("fault ") else f"{name} {fault!r}: {msg}"
    return None
