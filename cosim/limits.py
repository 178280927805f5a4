"""The allowed range of each rig input and the one-line refusals naming the option that gave it.

:data:`LIMITS` is the one table of the batch grid's numeric keys (docs/batch.md); `gear-cosim simulate`
and the demo check their options against it. The refusals (`limit_problem`, `fault_problem`,
`fault_json_problem`, `rig_limit_problem`) return the message instead of raising, told in the caller's
terms (a grid key such as ``load_Nm`` or an option such as ``--load-nm``); a fault's JSON form is judged
by `fault_json_problem` alone, for the CLIs and the batch grid alike. Light on purpose: the standard library and
`cosim.ssp` only, the fault model imported when a fault is checked, so a command can check its options
before it imports what runs (`cosim.batch` takes ~0.3 s).

Example
-------
>>> limit_problem("step_s", 0.01, "--step")
"--step must be in [1e-06, 0.001] s (the rig's coupling diverges at larger steps), got 0.01"
>>> fault_problem("crack:150", "rig", "--fault")
"--fault 'crack:150': crack level must be in (0, 100] %, got 150.0"
>>> fault_problem('{"faults": [{"type": "crack", "c1_mm": null}]}', "rig", "--fault")  # doctest: +NORMALIZE_WHITESPACE
'--fault: faults[0].c1_mm must be a number in (0, 1.51907] mm (crack up to the centre line), got null
(a JSON number, not null, a text, true/false or a list)'
"""

from __future__ import annotations

import argparse
import json
import math
import re
from typing import Callable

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

#: the grid's integer keys and their ranges (both ends inclusive); the training seeds of gear-classify too
INTEGER_LIMITS: dict[str, tuple[int, int]] = {"seed": (0, 2**32 - 1), "accuracy_grade": (0, 12),
                                              # GearPair's Integer parameters are FMI int32: a larger
                                              # number would reach the FMU negative
                                              "pinion_specimen": (0, 2**31 - 1),
                                              "gear_specimen": (0, 2**31 - 1), "mounting": (0, 2**31 - 1)}

#: why a range of :data:`LIMITS` is what it is, where the bound is physics rather than a guard against typos
LIMIT_REASONS: dict[str, str] = {"step_s": RIG_STEP_LIMIT_REASON}


def integer_range_text(key: str) -> str:
    """The range of the integer key `key` of :data:`INTEGER_LIMITS` as refusals and help texts state
    it: ``[0, 2**32)`` for a seed (Python's notation, as ``--seed 2**32`` is read nowhere else),
    ``[0, 12]`` for ``accuracy_grade``.

    >>> integer_range_text("seed"), integer_range_text("accuracy_grade")
    ('[0, 2**32)', '[0, 12]')
    """
    lo, hi = INTEGER_LIMITS[key]
    return f"[{lo}, 2**32)" if hi == 2**32 - 1 else f"[{lo}, {hi}]"


def range_text(key: str) -> str:
    """The range of `key` as a refusal states it: ``in [1e-06, 0.001] s (<reason>)``."""
    lo, hi, lo_in, hi_in, unit = LIMITS[key]
    reason = f" ({LIMIT_REASONS[key]})" if key in LIMIT_REASONS else ""
    return f"in {'[' if lo_in else '('}{lo:g}, {hi:g}{']' if hi_in else ')'} {unit}{reason}"


def within_limits(key: str, x: float) -> bool:
    """True when `x` is finite and in the range :data:`LIMITS` gives `key`."""
    lo, hi, lo_in, hi_in, _ = LIMITS[key]
    return math.isfinite(x) and (x >= lo if lo_in else x > lo) and (x <= hi if hi_in else x < hi)


def shown_number(x: float) -> str:
    """`x` as a refusal shows it: ``%g`` when that is `x` (``1000``, not ``1000.0``), else the shortest
    text that is (``repr``), so that a value just outside a range is never shown as its bound
    (0.00099999999 is not "0.001") nor a tiny one with digits it does not have (1e-320, not 9.99989e-321)."""
    short, exact = f"{x:g}", repr(float(x))
    return short if not math.isfinite(x) or (float(short) == x and len(short) <= len(exact)) else exact


def integer_option(name: str, rule: str) -> Callable[[str], int]:
    """An argparse `type` for the integer option `name`: a text that is no integer (``-1e3``, ``2.5``,
    ``abc``) is refused naming the option and its range `rule` (``">= 1"``, ``"in [4, 20000]"``), where
    argparse's own ``int`` said "invalid int value" without the range; the range is checked where the
    value is used (the command's own refusal, e.g. ``--workers must be >= 1, got 0``).

    >>> integer_option("--workers", ">= 1")("-1e3")
    Traceback (most recent call last):
    argparse.ArgumentTypeError: --workers must be an integer >= 1, got '-1e3'
    >>> integer_option("--workers", ">= 1")("1_000")
    Traceback (most recent call last):
    argparse.ArgumentTypeError: --workers must be an integer >= 1, got '1_000'
    """
    def parse(text: str) -> int:
        # ASCII digits with an optional sign: int() also takes "1_000", " 5" and non-ASCII digits
        if not re.fullmatch(r"[-+]?[0-9]+", text):
            raise argparse.ArgumentTypeError(f"{name} must be an integer {rule}, got {text!r}")
        return int(text)
    parse.__name__ = "int"
    return parse


def limit_problem(key: str, x: float, name: str) -> str | None:
    """Why `x` is not a value of `key` (None if it is): the range of :data:`LIMITS`, the value named
    `name` (a CLI's option, e.g. ``--speed-rpm`` for ``speed_rpm``) and shown with every digit it needs."""
    if within_limits(key, x):
        return None
    return f"{name} must be {range_text(key)}, got {shown_number(x)}"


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


#: the endings of a fault JSON object's numeric keys (docs/faults.md: lengths in mm, angles in degrees, levels in %)
FAULT_NUMBER_KEY_ENDINGS = ("_mm", "_deg", "_pct")
#: the fault JSON keys whose values are lists of objects (docs/faults.md)
FAULT_LIST_KEYS = ("faults", "pits")

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def metres_to_mm(message: str) -> str:
    """"c1_m must be in (0, 0.0039] m ..., got 0.05" -> "c1_mm must be in (0, 3.9] mm ..., got 50":
    a fault JSON object is written in mm (docs/faults.md), so the fault model's refusals (in metres)
    are told in mm too; any other message unchanged."""
    m = re.match(rf"^(\w+?)_m must be (.*?) m\b(.*), got ({_NUM}|[-+]?(?:nan|inf))$", message)
    if not m:
        return message
    name, rule, rest, got = m.groups()
    mm = lambda t: f"{float(t.group(0)) * 1e3:.6g}"  # noqa: E731
    # a number standing alone (not the 1 of "c1max"), and the other keys it names in metres ("c2_m")
    rule = re.sub(rf"(?<![\w.]){_NUM}", mm, rule)
    rule, rest = (re.sub(r"\b(\w+)_m\b", r"\1_mm", t) for t in (rule, rest))
    return f"{name}_mm must be {rule} mm{rest}, got {float(got) * 1e3:.6g}"


class _RepeatedKey(ValueError):
    pass


def _no_repeated_keys(pairs):
    seen = {}
    for k, v in pairs:
        if k in seen:
            raise _RepeatedKey(k)
        seen[k] = v
    return seen


def load_fault_json(text: str, where: str) -> tuple[object, str | None]:
    """``(object, None)`` of fault JSON text, else ``(None, why)``: text that is no JSON, nested deeper
    than the parser goes (a traceback before), or an object that repeats a key (JSON keeps the last
    silently: ``{"c1_mm": 1, "c1_mm": 2}`` was a 2 mm crack)."""
    try:
        return json.loads(text, object_pairs_hook=_no_repeated_keys), None
    except _RepeatedKey as exc:
        return None, f"{where}: the key {json.dumps(exc.args[0])} is given twice in one object (JSON would keep the last)"
    except RecursionError:
        return None, f"{where}: the JSON is nested too deeply to read (a fault object is a few levels deep)"
    except ValueError as exc:
        return None, f"{where} must be valid JSON ({getattr(exc, 'msg', exc)})"


def _shown_json(v) -> str:
    """`v` as the JSON that gave it (``null``, ``true``, ``"2"``, ``[1]``; 1e400, beyond a double: Infinity)."""
    try:
        return json.dumps(v)
    except (TypeError, ValueError):
        return repr(v)


def _model_rule(obj: dict, path: tuple, key: str, preset: str) -> str:
    """The fault model's range of the numeric `key` at `path` in `obj` (``" in (0, 3.90508] mm (crack up to
    the centre line)"``), asked of `gearte_physics.faults.parse_fault` with an out-of-range value put there
    (-1, then NaN), so that the range is stated once, by the model, on this preset's geometry; '' when
    the model does not say it in the key's terms."""
    import copy

    from gearte_physics.faults import parse_fault

    names = [key, *([f"{key[:-4]}_rad"] if key.endswith("_deg") else []),
             *(["crack level"] if key == "level_pct" else [])]
    for probe in (-1.0, math.nan):
        trial = copy.deepcopy(obj)
        node = trial
        for step in path[:-1]:
            node = node[step]
        node[path[-1]] = probe
        try:
            parse_fault(trial, preset=preset)
        except Exception as exc:  # noqa: BLE001 (the model's message, whatever it raised)
            msg = metres_to_mm(str(exc))
            name = next((n for n in names if msg.startswith(f"{n} must be ")), None)
            if name is not None and ", got " in msg:
                return " " + msg[len(name) + len(" must be "):msg.rindex(", got ")]
    return ""


def fault_json_type_problem(obj, preset: str, where: str = "fault JSON") -> str | None:
    """Why a fault JSON object (``{"faults": [...]}``) holds a value of a type its schema (docs/faults.md)
    does not have (None if it does not), told before the fault model sees it, naming the value by its
    place (``faults[0].c1_mm``) and, for a number, its allowed range on `preset`: a number given as
    null, a text, true/false, a list or an object, or as NaN/Infinity (or beyond a double, 1e400), which
    the model took silently (``true`` a 1 mm crack, ``"c2_mm": NaN``), refused without naming the key
    ("float() argument must be ... not 'NoneType'"), or let through as a traceback; a tooth or pit count
    that is no integer (``"count": 2.5`` was 2 pits); a pitting level other than 30, 50 or 80 (50.5 was
    50); a list of faults or pits that is no list of objects; a label that is no text."""
    from gearte_physics.faults import PITTING_LEVELS_PCT
    from gearte_physics.presets import get_preset

    from cosim import doc_url

    if not isinstance(obj, dict) or "faults" not in obj:
        # the form itself, told in JSON (the model's message showed a Python repr: None, 'x')
        got = (f"an object with the keys {', '.join(json.dumps(k) for k in obj)}" if isinstance(obj, dict) and obj
               else _shown_json(obj))
        return (f'{where} must be a JSON object {{"faults": [...]}} (a list of fault objects, '
                f'{doc_url("faults.md")}), got {got}')
    teeth = get_preset(preset).pair.pinion.teeth

    def number(v, place, path, key) -> str | None:
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            return None
        finite = "finite " if isinstance(v, float) else ""
        why = "" if finite else " (a JSON number, not null, a text, true/false or a list)"
        rule = _model_rule(obj, path, key, preset)
        return f"{where}: {place} must be a {finite}number{rule}, got {_shown_json(v)}{why}"

    def walk(v, at: str, path: tuple, kind) -> str | None:
        items = v.items() if isinstance(v, dict) else enumerate(v)
        for k, x in items:
            place = k if not at else f"{at}.{k}" if isinstance(k, str) else f"{at}[{k}]"
            here = (*path, k)
            if isinstance(k, str) and k.endswith(FAULT_NUMBER_KEY_ENDINGS):
                why = number(x, place, here, k)
                if not why and k == "level_pct" and kind == "pitting" and float(x) not in PITTING_LEVELS_PCT:
                    why = (f"{where}: {place} must be one of {', '.join(map(str, PITTING_LEVELS_PCT))} % "
                           f"(pitting), got {_shown_json(x)}")
            elif k in ("tooth", "count"):
                rule = f"in [0, {teeth - 1}] (pinion teeth)" if k == "tooth" else ">= 1"
                why = (None if isinstance(x, int) and not isinstance(x, bool)
                       else f"{where}: {place} must be an integer {rule}, got {_shown_json(x)}")
            elif k in FAULT_LIST_KEYS:
                why = (None if isinstance(x, list)
                       else f"{where}: {place} must be a list of objects, got {_shown_json(x)}")
                for j, y in enumerate(x if isinstance(x, list) else ()):
                    why = why or (None if isinstance(y, dict)
                                  else f"{where}: {place}[{j}] must be an object, got {_shown_json(y)}")
                    why = why or walk(y, f"{place}[{j}]", (*here, j),
                                      y.get("type") if k == "faults" else kind)
            elif k == "label":
                why = (None if isinstance(x, str)
                       else f"{where}: {place} must be a text, got {_shown_json(x)}")
            elif isinstance(x, (dict, list)):
                why = walk(x, place, here, kind)
            else:
                why = None
            if why:
                return why
        return None

    return walk(obj, "", (), None)


#: the keys of the JSON fault form (docs/faults.md) that `gearte_physics.faults.faults_from_dict` reads,
#: per object: the top level, a fault entry (common keys, then per type and form), a pit (per shape).
#: A key outside these was ignored without a word ("Tooth": 5 put the crack on tooth 0);
#: tests/test_bad_input.py checks the table against the keys faults_from_dict reads.
FAULT_JSON_KEYS: dict[str, tuple[str, ...]] = {
    "top": ("faults", "label"),
    "entry": ("type", "tooth"),
    "broken": (),
    "crack level": ("level_pct", "inclination_deg"),
    "crack": ("c1_mm", "c2_mm", "inclination_deg", "start_y_mm", "start_radius_mm"),
    "pitting level": ("level_pct", "depth_mm"),
    "pitting": ("pits",),
    "circular pit": ("shape", "center_y_mm", "center_radius_mm", "radius_mm", "depth_mm", "count"),
    "rectangular pit": ("shape", "center_y_mm", "center_radius_mm", "radial_extent_mm", "y_min_mm", "y_max_mm",
                        "face_length_mm", "depth_mm"),
}
FAULT_TYPES = ("crack", "pitting", "broken")


def _unknown_key_problem(obj: dict, allowed: tuple[str, ...], place: str, what: str, where: str,
                         near_pool: tuple[str, ...] = ()) -> str | None:
    """The first key of `obj` outside `allowed`, named with the object's `place` and `what` it is, and
    the closest key of `allowed` or `near_pool` (the same fault's other form) as a hint."""
    import difflib

    for k in obj:
        if k not in allowed:
            pool = tuple(dict.fromkeys(allowed + near_pool))
            near = [a for a in pool if a.lower() == k.lower()] or difflib.get_close_matches(k, pool, n=1, cutoff=0.6)
            hint = f"; did you mean {json.dumps(near[0])}?" if near else ""
            keys = ", ".join(json.dumps(a) for a in allowed)
            return f"{where}: {place} has the key {json.dumps(k)}, not a key of {what} ({keys}){hint}"
    return None


def fault_json_key_problem(obj: dict, where: str = "fault JSON") -> str | None:
    """Why the fault JSON object `obj` (``{"faults": [...]}``, its values' types already checked by
    `fault_json_type_problem`) holds a key its schema does not have, an entry without a known
    ``"type"``, a crack or pitting given in two forms at once (a level and its own sizes), or two
    faults on one tooth; None if it holds none of these. Keys and values are named as JSON."""
    why = _unknown_key_problem(obj, FAULT_JSON_KEYS["top"], "the object", 'the fault form ({"faults": [...]})', where)
    if why:
        return why
    types = ", ".join(map(json.dumps, FAULT_TYPES))
    teeth: dict[int, int] = {}
    for i, e in enumerate(obj.get("faults", [])):
        at = f"faults[{i}]"
        if "type" not in e:
            return f'{where}: {at} misses the required key "type" (one of {types})'
        kind = e["type"]
        if kind not in FAULT_TYPES:
            return f'{where}: {at}.type must be one of {types}, got {_shown_json(kind)}'
        form = f"{kind} level" if "level_pct" in e and kind != "broken" else kind
        other = [k for k in e if k in FAULT_JSON_KEYS[kind] and k not in FAULT_JSON_KEYS[form]]
        if other:
            return (f'{where}: {at} gives both "level_pct" and {json.dumps(other[0])}: a {kind} is given '
                    f'by its level or by its own sizes, not both')
        what = (f"a {kind} entry" + (" given by its level" if form.endswith("level") else "")
                + (" (a broken tooth has no sizes)" if kind == "broken" else ""))
        pool = FAULT_JSON_KEYS[kind] + FAULT_JSON_KEYS.get(f"{kind} level", ())
        why = _unknown_key_problem(e, FAULT_JSON_KEYS["entry"] + FAULT_JSON_KEYS[form], at, what, where, pool)
        if why:
            return why
        for j, q in enumerate(e.get("pits", []) if form == "pitting" else ()):
            shape = q.get("shape", "circular")
            if shape not in ("circular", "rectangular"):
                break                                   # the model refuses the shape, naming it
            why = _unknown_key_problem(q, FAULT_JSON_KEYS[f"{shape} pit"], f"{at}.pits[{j}]", f"a {shape} pit", where,
                                       FAULT_JSON_KEYS["circular pit"] + FAULT_JSON_KEYS["rectangular pit"])
            if why:
                return why
        tooth = e.get("tooth", 0)
        if tooth in teeth:
            return f"{where}: faults[{teeth[tooth]}] and {at} are both on tooth {tooth} (one fault per tooth)"
        teeth[tooth] = i
    return None


def _misses_key(entry: dict, preset: str) -> bool:
    """Whether the fault model, given `entry` alone, asks for a key it does not hold."""
    from gearte_physics.faults import parse_fault

    try:
        parse_fault({"faults": [entry]}, preset=preset)
    except KeyError:
        return True
    except Exception:  # noqa: BLE001 (another refusal: not the missing key's entry)
        return False
    return False


def fault_json_problem(obj, preset: str, where: str = "fault JSON") -> str | None:
    """Why the fault JSON object `obj` cannot be built on `preset` (None if it can), one line starting
    with `where` (``--fault-file f.json``): a value of the wrong type (`fault_json_type_problem`), a key
    missing from an entry (named with the entry), or the fault model's refusal in the file's units (mm)."""
    from gearte_physics.faults import parse_fault

    from cosim import doc_url

    why = fault_json_type_problem(obj, preset, where) or fault_json_key_problem(obj, where)
    if why:
        return why
    try:
        parse_fault(obj, preset=preset)
    except KeyError as exc:
        key = exc.args[0] if exc.args else "?"
        entries = obj.get("faults", [])
        idx = next((i for i, e in enumerate(entries) if _misses_key(e, preset)), None)
        at = f"faults[{idx}] ({entries[idx]['type']})" if idx is not None else "an entry"
        return f"{where}: {at} misses the required key {json.dumps(key)} ({doc_url('faults.md')})"
    except ValueError as exc:
        return f"{where}: {metres_to_mm(str(exc))}"
    except Exception as exc:  # noqa: BLE001 (a defect of the fault model: still this fault's refusal, no traceback)
        return f"{where}: cannot be built ({type(exc).__name__}: {exc})"
    return None


def fault_number_problem(fault, where: str, preset: str = "table2") -> str | None:
    """`fault_json_problem` of a fault given as JSON text (``{"faults": ...}``, read by `load_fault_json`) or
    as the object itself; None for a fault word (``crack:50``), which `parse_fault` judges."""
    if isinstance(fault, str):
        if not fault.lstrip().startswith("{"):
            return None
        fault, why = load_fault_json(fault, where)
        if why:
            return why
    return fault_json_problem(fault, preset, where)


def fault_problem(fault: str, preset: str, name: str) -> str | None:
    """Why `fault` (the fault text or JSON) cannot be built on `preset` (None if it can), named `name`
    (a CLI's option): for JSON, `fault_json_problem` (the place of the value, mm); for a fault word,
    `gearte_physics.faults.parse_fault`'s message, which names its own terms (the crack level, the
    tooth), told as the option's."""
    from gearte_physics.faults import parse_fault

    from cosim.outpaths import told_as_option

    if not isinstance(fault, str) or fault.lstrip().startswith("{"):
        return fault_number_problem(fault, name, preset)
    try:
        parse_fault(fault, preset=preset)
    except ValueError as exc:
        msg = str(exc)
        return told_as_option(msg, {"fault": name}) if msg.startswith("fault ") else f"{name} {fault!r}: {msg}"
    return None
