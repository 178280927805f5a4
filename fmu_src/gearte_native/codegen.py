"""The native FMUs' variables, generated from the variable table of the pythonfmu slaves.

The pythonfmu slave (``gearte_build/slaves/<Name>.py``) declares every variable once (``add_input``,
``add_parameter``, ``add_output``: name, causality, variability, unit, min, max, start, description).
Its model description, as pythonfmu's builder writes it, is the single source of both native files:

- ``<Name>/variables.h``: the C table (value references, types, causality, variability, ranges,
  starts, units) the shared layer and the model's C code use; committed beside the C sources, compiled
  into the binaries, and checked against the slave by the tests (:func:`variables_header`);
- the native FMU's ``modelDescription.xml``: the slave's, with this build's GUID and the
  ``<CoSimulation>`` capabilities of a C binary (:func:`native_model_description`).

So the two builds cannot disagree on a variable: change the slave, regenerate (``build.sh``), rebuild.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

__all__ = ["slave_model_description", "variables_header", "native_model_description", "table_digest"]

_CHILD = r"""
import importlib.util, sys
from xml.etree.ElementTree import tostring
script, resources = sys.argv[1], sys.argv[2]
name = script.replace("\\", "/").rsplit("/", 1)[-1][:-3]
spec = importlib.util.spec_from_file_location(name, script)
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
# as pythonfmu's builder does (pythonfmu.builder.get_model_description), with the folder holding
# gearte_physics as the resources
instance = getattr(module, name)(instance_name="dummyInstance", resources=resources)
if len(sys.argv) > 3:   # the parameters' rules (gearte_fmi check_parameters) as JSON
    import json
    rules = [{"name": p.name, "min": p.min, "max": p.max, "unset": p.unset, "allowed": p.allowed}
             for p in instance._params.values()]
    sys.stdout.write(json.dumps(rules))
else:
    sys.stdout.write(tostring(instance.to_xml(), encoding="unicode"))
"""


def slave_model_description(name: str) -> str:
    """The model description of the pythonfmu slave ``name`` (its class instantiated in a child
    process, as pythonfmu's builder does, so this process never imports the slave script)."""
    from gearte_build.build import SLAVE_SRC, package_dir

    script = SLAVE_SRC / f"{name}.py"
    if not script.is_file():
        raise ValueError(f"no pythonfmu slave {name!r} (expected {script})")
    resources = str(package_dir("gearte_physics").parent)
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(script), resources], capture_output=True,
                          text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"the model description of slave {name} could not be made:\n{proc.stderr}")
    return proc.stdout


def slave_parameter_rules(name: str) -> list[dict]:
    """The rules the pythonfmu slave ``name`` checks its parameters by at exitInitializationMode
    (gearte_fmi ``check_parameters``): per parameter its name, [min, max], the ``unset`` value that
    means "from preset" (or None) and the text of its allowed values (or None)."""
    import json

    from gearte_build.build import SLAVE_SRC, package_dir
    script = SLAVE_SRC / f"{name}.py"
    resources = str(package_dir("gearte_physics").parent)
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(script), resources, "rules"], capture_output=True,
                          text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"the parameter rules of slave {name} could not be made:\n{proc.stderr}")
    return json.loads(proc.stdout)


def _without_guid(xml: str) -> bytes:
    root = ET.fromstring(xml)
    root.attrib.pop("guid", None)   # random per instantiation; the build sets it
    root.attrib.pop("generationDateAndTime", None)   # the time of the build: left out of every FMU
    return ET.tostring(root, encoding="utf-8")


def table_digest(xml: str) -> str:
    """SHA-256 of the slave's model description minus its GUID and date: names the variable table."""
    return hashlib.sha256(_without_guid(xml)).hexdigest()


_TYPES = {"Real": "GV_REAL", "Integer": "GV_INTEGER", "Boolean": "GV_BOOLEAN", "String": "GV_STRING",
          "Enumeration": "GV_INTEGER"}
_CAUSALITIES = {"parameter": "GV_PARAMETER", "input": "GV_INPUT", "output": "GV_OUTPUT", "local": "GV_LOCAL"}
_VARIABILITIES = {"fixed": "GV_FIXED", "tunable": "GV_TUNABLE", "continuous": "GV_CONTINUOUS",
                  "discrete": "GV_DISCRETE"}


def _c_double(text: str | None, kind: str) -> str:
    if text is None:
        return "0.0"
    if kind == "Boolean":
        return {"true": "1.0", "false": "0.0"}[text]
    return repr(float(text))


def _c_string(text: str) -> str:
    if any(c in text for c in '"\\\n') or not text.isascii():
        raise ValueError(f"{text!r} cannot be a C string of the variable table")
    return f'"{text}"'


def _c_table_text(text: str | None) -> str:
    """A C string literal of an ASCII text of the variable table (quotes and backslashes escaped)."""
    text = text or ""
    if "\n" in text or not text.isascii():
        raise ValueError(f"{text!r} cannot be a C string of the variable table")
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _enum_range(root, declared: str) -> tuple[str, str]:
    for st in root.find("TypeDefinitions") or ():
        if st.get("name") == declared:
            values = [int(item.get("value")) for item in st.find("Enumeration")]
            return str(min(values)), str(max(values))
    raise ValueError(f"no Enumeration type {declared!r} in the model description")


def variables_header(name: str, xml: str | None = None, rules: list | None = None) -> str:
    """``<Name>/variables.h``: the C variable table of slave ``name`` (from ``xml``, its model
    description, or made now) and its parameters' rules (``rules``: slave_parameter_rules, or made now)."""
    xml = slave_model_description(name) if xml is None else xml
    rules = slave_parameter_rules(name) if rules is None else rules
    root = ET.fromstring(xml)
    rows, defines = [], []
    n_strings = 0
    vrs = {}
    for index, sv in enumerate(root.find("ModelVariables")):
        vname, vr = sv.get("name"), int(sv.get("valueReference"))
        if vr != index:
            raise ValueError(f"{name}: variable {vname} has value reference {vr}, expected {index} (the native "
                             f"layer indexes its values by value reference)")
        (typ,) = [child for child in sv if child.tag in ("Real", "Integer", "Boolean", "String",
                                                         "Enumeration")]
        causality, variability = sv.get("causality"), sv.get("variability")
        if causality not in _CAUSALITIES:
            raise ValueError(f"{name}: variable {vname} has causality {causality}: the native layer has "
                             f"parameters, inputs, outputs and locals only")
        lo, hi = typ.get("min"), typ.get("max")
        kind = typ.tag
        if kind == "Enumeration":
            lo, hi = _enum_range(root, typ.get("declaredType"))
            kind = "Integer"
        if kind == "String":
            n_strings += 1
            start, text = "0.0", typ.get("start") or ""
        else:
            start, text = _c_double(typ.get("start"), kind), ""
        rows.append("    {%s, %s, %s, %s, %d, %s, %d, %s, %s, %s, %s}," % (
            _c_string(vname), _TYPES[typ.tag], _CAUSALITIES[causality], _VARIABILITIES[variability],
            lo is not None, _c_double(lo, kind), hi is not None, _c_double(hi, kind),
            start, _c_string(typ.get("unit") or ""), _c_table_text(text)))
        defines.append(f"#define VR_{vname} {vr}")
        vrs[vname] = vr
    rule_rows = []
    for r in rules:
        if r["name"] not in vrs:
            raise ValueError(f"{name}: parameter {r['name']} of the slave's rules has no variable")
        rule_rows.append("    {%d, %d, %s, %d, %s, %d, %s, %s}," % (
            vrs[r["name"]], r["min"] is not None, repr(float(r["min"] or 0)), r["max"] is not None,
            repr(float(r["max"] or 0)), r["unset"] is not None, repr(float(r["unset"] or 0)),
            _c_table_text(r["allowed"])))
    guard = f"GEARTE_{name.upper()}_VARIABLES_H"
    return "\n".join([
        f"/* {name}'s variables: GENERATED by gearte_native.codegen from the variable table of the",
        f" * pythonfmu slave gearte_build/slaves/{name}.py; do not edit. Regenerate: bash build.sh",
        f" * table sha256 {table_digest(xml)} */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        f'#define MODEL_NAME "{name}"',
        f"#define N_VARIABLES {len(rows)}",
        f"#define N_STRING_VARIABLES {n_strings}",
        f"#define N_PARAMETER_RULES {len(rule_rows)}",
        *defines,
        "",
        "extern const gv_variable MODEL_VARIABLES[N_VARIABLES];",
        "extern const gv_rule MODEL_PARAMETER_RULES[N_PARAMETER_RULES];",
        "#ifdef GEARTE_DEFINE_VARIABLES",
        "/* name, type, causality, variability, has_min, min, has_max, max, start, unit, start_text */",
        "const gv_variable MODEL_VARIABLES[N_VARIABLES] = {",
        *rows,
        "};",
        "/* the slave's check_parameters: vr, has_lo, lo, has_hi, hi, has_unset, unset, allowed text */",
        "const gv_rule MODEL_PARAMETER_RULES[N_PARAMETER_RULES] = {",
        *rule_rows,
        "};",
        "#endif",
        "",
        "#endif",
        "",
    ])


#: the <CoSimulation> attributes of a native binary (the rest is the slave's)
_NATIVE_COSIMULATION = {
    "needsExecutionTool": "false",
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",
    "canRunAsynchronuously": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "false",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false",
}


def native_model_description(name: str, guid: str, xml: str | None = None, version: str = "") -> bytes:
    """The native ``modelDescription.xml`` of ``name``: the slave's, with ``guid``, this build as the
    generation tool and a C binary's co-simulation capabilities."""
    xml = slave_model_description(name) if xml is None else xml
    root = ET.fromstring(xml)
    root.set("guid", guid)
    root.attrib.pop("generationDateAndTime", None)
    root.set("generationTool", f"gearte native (C99) {version}".strip())
    cs = root.find("CoSimulation")
    for key, value in _NATIVE_COSIMULATION.items():
        cs.set(key, value)
    cs.set("modelIdentifier", name)
    ET.indent(root, space="\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def stiffness_constants_header() -> str:
    """``GearPair/stiffness_constants.h``: the numbers the C mesh stiffness takes from gearte_physics
    (the Sainsot coefficient table, the hob of the fillet junction, the Gauss-Legendre rule and the
    cell counts of the fast path), written from their one place in the Python code."""
    import numpy as np

    from gearte_physics import fillet, stiffness

    if fillet.THETAF_READING != "fillet-junction":
        raise ValueError("the C mesh stiffness implements THETAF_READING = 'fillet-junction' only")
    lines = ["/* The constants of the C mesh stiffness: GENERATED by gearte_native.codegen from gearte_physics",
             " * (fillet.SAINSOT_COEFFICIENTS, HOB_*; stiffness._GL_X/_GL_W, _SUBCELLS); do not edit.",
             " * Regenerate: bash build.sh */",
             "#ifndef GEARTE_STIFFNESS_CONSTANTS_H", "#define GEARTE_STIFFNESS_CONSTANTS_H", ""]
    for key in ("L", "M", "P", "Q"):
        values = ", ".join(repr(float(v)) for v in fillet.SAINSOT_COEFFICIENTS[key])
        lines.append(f"static const double SAINSOT_{key}[6] = {{{values}}}; /* A, B, C, D, E, F */")
    lines += [f"#define HOB_ADDENDUM_COEF {float(fillet.HOB_ADDENDUM_COEF)!r}",
              f"#define HOB_TIP_RADIUS_COEF {float(fillet.HOB_TIP_RADIUS_COEF)!r}",
              f"#define GL_N {len(stiffness._GL_X)}",
              "static const double GL_X[GL_N] = {" + ", ".join(repr(float(v)) for v in stiffness._GL_X) + "};",
              "static const double GL_W[GL_N] = {" + ", ".join(repr(float(v)) for v in stiffness._GL_W) + "};",
              f"#define SUBCELLS {int(stiffness._SUBCELLS)}", "", "#endif", ""]
    assert np.array_equal(np.array([float(repr(float(v))) for v in stiffness._GL_X]), stiffness._GL_X)
    return "\n".join(lines)


def faults_constants_header() -> str:
    """``GearPair/faults_constants.h``: the numbers and words the C faults take from
    gearte_physics.faults and presets (the crack's section floor, the default pit depth and
    inclination, the paper's pitting levels, the pit cell count, the rig's physical faults, the grammar's
    words), written from their one place in the Python code."""
    from gearte_physics import faults, stiffness
    from gearte_physics.presets import RIG_FAULTS_PAPER

    rig = RIG_FAULTS_PAPER
    if set(rig) != {"crack", "double-crack", "broken", "pitting"} or rig["broken"]:
        raise ValueError("the C faults implement the rig faults crack, double-crack, broken, pitting as they are")
    levels = tuple(int(v) for v in faults.PITTING_LEVELS_PCT)
    fl = rig["pitting"]["face_lengths_mm"]
    d = repr
    lines = ["/* The constants of the C faults: GENERATED by gearte_native.codegen from gearte_physics (faults.py:",
             " * CRACK_MIN_SECTION_FRACTION, DEFAULT_PIT_DEPTH_M, DEFAULT_CRACK_INCLINATION_RAD, PITTING_LEVELS_PCT,",
             " * FAULT_WORDS, _TABLE2_MODULE_M; stiffness._PIT_SUBCELLS; presets.RIG_FAULTS_PAPER); do not edit.",
             " * Regenerate: bash build.sh */",
             "#ifndef GEARTE_FAULTS_CONSTANTS_H", "#define GEARTE_FAULTS_CONSTANTS_H", "",
             f"#define CRACK_MIN_SECTION_FRACTION {d(float(faults.CRACK_MIN_SECTION_FRACTION))}",
             f"#define DEFAULT_PIT_DEPTH_M {d(float(faults.DEFAULT_PIT_DEPTH_M))}",
             f"#define DEFAULT_CRACK_INCLINATION_RAD {d(float(faults.DEFAULT_CRACK_INCLINATION_RAD))}",
             f"#define TABLE2_MODULE_M {d(float(faults._TABLE2_MODULE_M))}",
             f"#define PIT_SUBCELLS {int(stiffness._PIT_SUBCELLS)}",
             f"#define N_PITTING_LEVELS {len(levels)}",
             "static const int PITTING_LEVELS_PCT[N_PITTING_LEVELS] = {" + ", ".join(map(str, levels)) + "};",
             f'#define PITTING_LEVELS_TEXT "{", ".join(map(str, levels))}"',
             f'#define FAULT_WORDS_TEXT "{", ".join(faults.FAULT_WORDS)}"',
             f"#define RIG_CRACK_LENGTH_MM {d(float(rig['crack']['length_mm']))}",
             f"#define RIG_CRACK_INCLINATION_DEG {d(float(rig['crack']['inclination_from_centre_line_deg']))}",
             f"#define RIG_DOUBLE_CRACK_LENGTH_MM {d(float(rig['double-crack']['length_mm']))}",
             f"#define RIG_DOUBLE_CRACK_INCLINATION_DEG "
             f"{d(float(rig['double-crack']['inclination_from_centre_line_deg']))}",
             f"#define RIG_DOUBLE_CRACK_TOOTH_SPACING {int(rig['double-crack']['tooth_spacing'])}",
             f"#define RIG_PITTING_N {len(fl)}",
             "static const double RIG_PITTING_FACE_LENGTHS_MM[RIG_PITTING_N] = {"
             + ", ".join(d(float(v)) for v in fl) + "};",
             f"#define RIG_PITTING_RADIAL_EXTENT_MM {d(float(rig['pitting']['radial_extent_mm']))}",
             f"#define RIG_PITTING_DEPTH_MM {d(float(rig['pitting']['depth_mm']))}",
             f"#define RIG_PITTING_TOP_BELOW_TIP_MM {d(float(rig['pitting']['top_below_tip_mm']))}",
             "", "#endif", ""]
    return "\n".join(lines)


def _c_text(text: str) -> str:
    """``text`` as a C string literal (ASCII; quotes and backslashes escaped)."""
    if not text.isascii() or "\n" in text:
        raise ValueError(f"{text!r} cannot be a C string of a constants header")
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def housing_constants_header() -> str:
    """``GearPair/housing_constants.h``: what the C housing chain takes from gearte_physics.housing and
    aa_prototypes (DEFAULT_MODES, the grammar's texts, fields and ranges as the messages print them, the
    seat stiffness bound, HousingChain's defaults, the analogue prototypes), written from their one
    place in the Python code."""
    import dataclasses

    from gearte_physics import aa_prototypes as aa
    from gearte_physics import housing as hs

    d = repr
    fields = list(hs.MODE_FIELDS)
    if fields != ["f", "zeta", "m", "seats", "sensor"] or hs.COUPLINGS != ("two-way", "one-way"):
        raise ValueError("the C housing grammar implements the fields f, zeta, m, seats, sensor and the couplings "
                         "two-way, one-way as they are")
    lines = ["/* The constants of the C housing chain: GENERATED by gearte_native.codegen from gearte_physics",
             " * (housing.py: DEFAULT_MODES, MODES_GRAMMAR, MODE_FIELDS, MAX_MODES, ECHO_CHARS,",
             " * MIN_SEAT_TO_BEARING_STIFFNESS, HousingChain's defaults; aa_prototypes.py); do not edit.",
             " * Regenerate: bash build.sh */",
             "#ifndef GEARTE_HOUSING_CONSTANTS_H", "#define GEARTE_HOUSING_CONSTANTS_H", "",
             f"#define MAX_MODES {int(hs.MAX_MODES)}",
             f"#define ECHO_CHARS {int(hs.ECHO_CHARS)}",
             f"#define MIN_SEAT_TO_BEARING_STIFFNESS {d(float(hs.MIN_SEAT_TO_BEARING_STIFFNESS))}",
             f"#define MIN_SEAT_TO_BEARING_STIFFNESS_TEXT {_c_text(f'{hs.MIN_SEAT_TO_BEARING_STIFFNESS:g}')}",
             f"#define MODES_GRAMMAR {_c_text(hs.MODES_GRAMMAR)}",
             f"#define MODES_GRAMMAR_EACH {_c_text(hs.MODES_GRAMMAR.split(', each ')[1])}",
             f"#define MODE_FIELDS_TEXT {_c_text(', '.join(n + '=' for n in hs.MODE_FIELDS))}",
             "/* the fields f, zeta, m, seats, sensor: [lo, hi] and the range as the messages print it */",
             f"#define N_MODE_FIELDS {len(fields)}",
             "static const char *const MODE_FIELD_NAMES[N_MODE_FIELDS] = {"
             + ", ".join(_c_text(n) for n in fields) + "};",
             "static const double MODE_FIELD_LO[N_MODE_FIELDS] = {"
             + ", ".join(d(float(hs.MODE_FIELDS[n][0])) for n in fields) + "};",
             "static const double MODE_FIELD_HI[N_MODE_FIELDS] = {"
             + ", ".join(d(float(hs.MODE_FIELDS[n][1])) for n in fields) + "};",
             "static const char *const MODE_FIELD_RANGE_TEXT[N_MODE_FIELDS] = {"
             + ", ".join(_c_text(f"[{lo:g}, {hi:g}]" + (f" {u}" if u else ""))
                         for lo, hi, u in hs.MODE_FIELDS.values()) + "};",
             "/* DEFAULT_MODES: frequency_Hz, damping_ratio, modal_mass_kg, participation[4], sensor_participation */",
             f"#define N_DEFAULT_MODES {len(hs.DEFAULT_MODES)}",
             "static const double DEFAULT_MODES[N_DEFAULT_MODES][8] = {"]
    for m in hs.DEFAULT_MODES:
        vals = [m.frequency_Hz, m.damping_ratio, m.modal_mass_kg, *m.participation, m.sensor_participation]
        lines.append("    {" + ", ".join(d(float(v)) for v in vals) + "},")
    lines.append("};")
    defaults = {f.name: f.default for f in dataclasses.fields(hs.HousingChain) if f.init}
    if defaults["aa_kind"] not in ("elliptic", "butterworth") or defaults["coupling"] != "two-way":
        raise ValueError("unexpected HousingChain defaults")
    lines.append("/* HousingChain's defaults */")
    for name in ("sensor_resonance_Hz", "sensor_damping_ratio", "sensitivity_V_per_m_s2", "aa_passband_Hz",
                 "aa_ripple_dB", "aa_stopband_dB", "sample_rate_Hz"):
        lines.append(f"#define CHAIN_DEFAULT_{name.upper()} {d(float(defaults[name]))}")
    lines += [f"#define CHAIN_DEFAULT_AA_ORDER {int(defaults['aa_order'])}",
              f"#define CHAIN_DEFAULT_AA_KIND_IS_ELLIPTIC {int(defaults['aa_kind'] == 'elliptic')}",
              "/* aa_prototypes: {kind: {order: (zeros, poles, gain)}} as (re, im) pairs, unit passband edge */",
              f"#define AA_ELLIPTIC_RIPPLE_DB {d(float(aa.ELLIPTIC_RIPPLE_DB))}",
              f"#define AA_ELLIPTIC_STOPBAND_DB {d(float(aa.ELLIPTIC_STOPBAND_DB))}",
              "typedef struct { int order, n_zeros; double zeros[8][2], poles[8][2], gain; } aa_prototype;"]
    for kind, table in (("ELLIPTIC", aa.ELLIPTIC), ("BUTTERWORTH", aa.BUTTERWORTH)):
        if sorted(table) != [4, 5, 6, 7, 8]:
            raise ValueError("the C housing chain takes the prototypes of orders 4..8")
        lines.append(f"static const aa_prototype AA_{kind}[5] = {{")
        for order in sorted(table):
            z, p, k = table[order]
            zs = ", ".join(f"{{{d(float(x.real))}, {d(float(x.imag))}}}" for x in complex_list(z))
            ps = ", ".join(f"{{{d(float(x.real))}, {d(float(x.imag))}}}" for x in complex_list(p))
            lines.append(f"    {{{order}, {len(z)}, {{{zs or '{0.0, 0.0}'}}}, {{{ps}}}, {d(float(k))}}},")
        lines.append("};")
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def complex_list(values) -> list:
    """``values`` (a numpy array, real or complex) as Python complex numbers."""
    return [complex(v) for v in values]


def pytext_constants_header() -> str:
    """``GearPair/pytext_constants.h``: the Unicode facts of Python's text rules the C messages need,
    from this Python's own ``str`` (``str.isspace``: what ``strip``/``split`` remove; the code points
    ``repr`` escapes, i.e. not ``str.isprintable``), as sorted ranges."""
    import sys
    import unicodedata

    spaces = [c for c in range(0x110000) if chr(c).isspace()]
    ranges = []
    for c in range(0x80, 0x110000):
        if not chr(c).isprintable():
            if ranges and ranges[-1][1] == c - 1:
                ranges[-1][1] = c
            else:
                ranges.append([c, c])
    rows = [", ".join(f"{{0x{a:X}, 0x{b:X}}}" for a, b in ranges[i:i + 6]) for i in range(0, len(ranges), 6)]
    return "\n".join([
        "/* Python's Unicode text facts for the C messages: GENERATED by gearte_native.codegen from Python "
        f"{sys.version_info.major}.{sys.version_info.minor}'s str",
        f" * (Unicode {unicodedata.unidata_version}: str.isspace, str.isprintable); do not edit. Regenerate: bash build.sh */",
        "#ifndef GEARTE_PYTEXT_CONSTANTS_H", "#define GEARTE_PYTEXT_CONSTANTS_H", "",
        f"#define PT_N_SPACES {len(spaces)}",
        "static const unsigned long PT_SPACES[PT_N_SPACES] = {" + ", ".join(f"0x{c:X}" for c in spaces) + "};",
        "/* the non-ASCII code points that are not printable (repr escapes them): [first, last] */",
        f"#define PT_N_UNPRINTABLE {len(ranges)}",
        "static const unsigned long PT_UNPRINTABLE[PT_N_UNPRINTABLE][2] = {",
        *(f"    {r}," for r in rows),
        "};", "", "#endif", ""])


def _widths(known, rabs: int, z: float):
    """The doubles w with fl(rabs w) = z, intersected with ``known`` (None: no constraint yet)."""
    import numpy as np

    near = {z / rabs}
    for _ in range(3):
        near |= {float(np.nextafter(c, d)) for c in list(near) for d in (np.inf, -np.inf)}
    ok = {c for c in near if rabs * c == z}
    return ok if known is None else known & ok


def ziggurat_tables_header(n_streams: int = 24, draws_per_stream: int = 50_000) -> str:
    """``src/ziggurat_tables.h``: the layer tables of numpy's 256-layer ziggurat normal sampler
    (``Generator.standard_normal``), recovered from numpy's own draws.

    numpy's layer abscissae ``x_i`` cannot be recomputed to the last bit from the published constants
    (r, v: they were made by an unpublished procedure), so they are read off numpy's behaviour: a
    draw that takes the fast path returns ``rabs * w_i`` for the 52-bit ``rabs`` and layer ``i`` of the
    raw PCG64 word it used (``PCG64.random_raw`` gives those words), as does a draw accepted in the
    wedge, and the doubles ``w`` with ``fl(rabs w) = |z|`` for every such draw of a layer leave exactly
    one candidate, ``w_i`` (checked;
    ``x_i = 2^52 w_i``). Draws are attributed to raw words by replaying numpy's algorithm with
    approximate tables (a double-precision recurrence, 1e-10 relative) and a margin of 1e-8 around
    each threshold (a draw inside a margin is refused: none occurs). Then, as numpy defines them,
    ``k_i = floor(2^52 x_{i-1} / x_i)`` (``x_{-1} = x_255 = r``, ``k_1 = 0``), ``f_i = exp(-x_i^2 / 2)``
    (``f_0 = 1``); every observed draw is checked to fall on the side of ``k_i`` its path says.
    tests/test_native_rng.py checks the C sampler bit for bit against numpy over many streams.
    """
    import math

    import numpy as np

    two52 = 2.0 ** 52
    # approximate tables, only to attribute draws to raw words
    r, v = 3.6541528853610088, 0.00492867323397465524494
    x = np.zeros(256)
    x[255], f = r, math.exp(-0.5 * r * r)
    x[0] = v / f
    for i in range(255, 1, -1):
        x[i - 1] = math.sqrt(-2.0 * math.log(v / x[i] + math.exp(-0.5 * x[i] * x[i])))
    k_approx = np.array([two52 * r / x[0], 0.0] + [two52 * x[i - 1] / x[i] for i in range(2, 256)])
    mask52 = (1 << 52) - 1
    candidates: list = [None] * 256
    fast: list = [[] for _ in range(256)]
    slow: list = [[] for _ in range(256)]
    for stream in range(n_streams):
        ss = [0x5A494747, stream]   # "ZIGG", stream: any entropy does
        raw = np.random.PCG64(np.random.SeedSequence(ss)).random_raw(int(draws_per_stream * 1.3) + 100).tolist()
        zs = np.random.default_rng(np.random.SeedSequence(ss)).standard_normal(draws_per_stream).tolist()
        p = 0
        for z in zs:
            while True:
                word = raw[p]
                p += 1
                idx, rabs = word & 0xFF, ((word >> 8) >> 1) & mask52
                if abs(rabs - k_approx[idx]) <= 1e-8 * k_approx[idx] + 1:
                    raise RuntimeError("a draw fell inside a threshold margin: use other streams")
                if rabs < k_approx[idx]:
                    fast[idx].append(rabs)
                    candidates[idx] = _widths(candidates[idx], rabs, abs(z))
                    break
                slow[idx].append(rabs)
                if idx == 0:   # the tail: pairs of doubles until one is accepted
                    while True:
                        u1, u2 = (raw[p] >> 11) / 9007199254740992.0, (raw[p + 1] >> 11) / 9007199254740992.0
                        p += 2
                        xx, yy = -(1.0 / r) * math.log1p(-u1), -math.log1p(-u2)
                        if yy + yy > xx * xx:
                            break
                    break
                p += 1   # the wedge's double
                if abs(abs(z) / rabs / (x[idx] / two52) - 1.0) < 1e-8:   # accepted in the wedge: this
                    candidates[idx] = _widths(candidates[idx], rabs, abs(z))   # word's value (layer 1: only so)
                    break
    if any(c is None or len(c) != 1 for c in candidates[1:]) or candidates[0] is None or len(candidates[0]) != 1:
        bad = {i: (None if c is None else len(c)) for i, c in enumerate(candidates) if c is None or len(c) != 1}
        raise RuntimeError(f"the layer widths were not recovered uniquely (layers {bad}): use more streams")
    wi = [next(iter(c)) for c in candidates]
    xs = [w * two52 for w in wi]
    ki = [math.floor(two52 * xs[255] / xs[0]), 0] + [math.floor(two52 * xs[i - 1] / xs[i]) for i in range(2, 256)]
    fi = [1.0] + [math.exp(-0.5 * xs[i] * xs[i]) for i in range(1, 256)]
    for i in range(256):
        if (fast[i] and max(fast[i]) >= ki[i]) or (slow[i] and min(slow[i]) < ki[i]):
            raise RuntimeError(f"layer {i}: the draws contradict k = floor(2^52 x_(i-1) / x_i)")
    rows = lambda vals, fmt: ",\n".join("    " + ", ".join(fmt(v) for v in vals[j:j + 3]) for j in range(0, 256, 3))
    return "\n".join([
        "/* numpy's 256-layer ziggurat tables for Generator.standard_normal: GENERATED by",
        " * gearte_native.codegen.ziggurat_tables_header from numpy's own draws (its docstring says how);",
        " * do not edit. Regenerate: REGENERATE_ZIGGURAT=1 bash build.sh */",
        "#ifndef GEARTE_ZIGGURAT_TABLES_H", "#define GEARTE_ZIGGURAT_TABLES_H", "", "#include <stdint.h>", "",
        "static const uint64_t ZIG_KI[256] = {", rows(ki, lambda k: f"0x{k:016X}u"), "};",
        "static const double ZIG_WI[256] = {", rows(wi, repr), "};",
        "static const double ZIG_FI[256] = {", rows(fi, repr), "};",
        f"#define ZIG_R {xs[255]!r}", f"#define ZIG_INV_R {1.0 / xs[255]!r}", "", "#endif", ""])


def _c_text(text: str) -> str:
    """A C string literal of an ASCII text."""
    if not text.isascii():
        raise ValueError(f"the C constants are ASCII, got {text!r}")
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def presets_constants_header() -> str:
    """``GearPair/presets_constants.h``: the presets as ``gearte_physics.presets`` builds them (every SI
    field of each :class:`Preset`, the names of its derived fields, its shafts' lengths), the String-free
    fault forms (``faults.FAULT_CLASS_FORMS``, the rig's physical fault words), the tip relief's bounds
    and shapes (``tip_relief``), the FMU parameter that sets each Preset field (the GearPair slave's
    ``PRESET_FIELD_PARAMETERS``), written from their one place in the Python code (repr: the same
    doubles)."""
    from gearte_physics import faults, presets, tip_relief

    d = lambda v: repr(float(v))
    lines = ["/* The constants of the C presets and of the FMU's parameter rules: GENERATED by gearte_native.codegen",
             " * from gearte_physics (presets.get_preset / PRESET_NAMES / RIG_FAULTS_PAPER, faults.FAULT_CLASS_FORMS,",
             " * tip_relief: MIN_RELIEF_M, MAX_RELIEF_M, MAX_RELIEF_SLOPE, _SLOPE_SLACK, RELIEF_SHAPES) and the GearPair",
             " * slave (PRESET_FIELD_PARAMETERS); do not edit.",
             " * Regenerate: bash build.sh */",
             "#ifndef GEARTE_PRESETS_CONSTANTS_H", "#define GEARTE_PRESETS_CONSTANTS_H", "",
             '#include "presets.h"', "",
             f"#define GP_N_PRESETS {len(presets.PRESET_NAMES)}",
             f"#define GP_PRESET_NAMES_TEXT {_c_text(' | '.join(presets.PRESET_NAMES))}",
             "static const gp_preset GP_PRESETS[GP_N_PRESETS] = {"]
    fields = ("inertia_pinion_kgm2", "inertia_gear_kgm2", "mass_pinion_kg", "mass_gear_kg", "bearing_stiffness_N_per_m",
              "bearing_damping_Ns_per_m", "density_kg_per_m3", "backlash_m", "k_shaft_in_Nm_per_rad",
              "k_shaft_out_Nm_per_rad", "c_shaft_in_Nms_per_rad", "c_shaft_out_Nms_per_rad", "inertia_shaft_in_kgm2",
              "inertia_shaft_out_kgm2", "tip_relief_pinion_m", "tip_relief_gear_m")
    for name in presets.PRESET_NAMES:
        p = presets.get_preset(name)
        unknown = set(p.derived) - {"inertia_pinion_kgm2", "inertia_gear_kgm2", "mass_pinion_kg", "mass_gear_kg"}
        if unknown:
            raise ValueError(f"preset {name}: the C presets derive masses and inertias only, not {sorted(unknown)}")

        def gear(g):
            return (f"{{{d(g.module_m)}, {int(g.teeth)}, {d(g.pressure_angle_rad)}, {d(g.width_m)}, "
                    f"{d(g.bore_radius_m)}, {d(g.addendum_coef)}, {d(g.clearance_coef)}}}")
        pair = p.pair
        lines += [f"    {{{_c_text(name)},",
                  f"     {{{gear(pair.pinion)},",
                  f"      {gear(pair.gear)}, {d(pair.youngs_modulus_Pa)}, {d(pair.poisson_ratio)}}},",
                  "     " + ", ".join(d(getattr(p, f)) for f in fields) + ",",
                  f"     {{{d(p.shaft_length_m[0])}, {d(p.shaft_length_m[1])}}}, {int(p.accuracy_grade)},",
                  "     {" + ", ".join(str(int(f in p.derived)) for f in
                                       ("inertia_pinion_kgm2", "inertia_gear_kgm2", "mass_pinion_kg",
                                        "mass_gear_kg")) + "}},"]
    lines += ["};", ""]
    forms = faults.FAULT_CLASS_FORMS
    lines += [f"#define GP_N_FAULT_CLASSES {len(forms)}",
              "/* faults.FAULT_CLASS_FORMS: word, levels, zero (fault_class = index + 1) */",
              "static const char *const GP_FAULT_CLASS_WORD[GP_N_FAULT_CLASSES] = {"
              + ", ".join(_c_text(f.word) for f in forms) + "};",
              "static const char *const GP_FAULT_CLASS_LEVELS[GP_N_FAULT_CLASSES] = {"
              + ", ".join(_c_text(f.levels) for f in forms) + "};",
              "static const char *const GP_FAULT_CLASS_ZERO[GP_N_FAULT_CLASSES] = {"]
    lines += [f"    {_c_text(f.zero)}," for f in forms]
    lines += ["};",
              "/* the words of presets.RIG_FAULTS_PAPER (the rig's physical faults: faults.has_physical_fault) */",
              f"#define GP_N_RIG_FAULT_WORDS {len(presets.RIG_FAULTS_PAPER)}",
              "static const char *const GP_RIG_FAULT_WORDS[GP_N_RIG_FAULT_WORDS] = {"
              + ", ".join(_c_text(w) for w in presets.RIG_FAULTS_PAPER) + "};",
              f"#define GP_RIG_PRESET_NAME {_c_text('rig')}",
              "",
              f"#define GP_MIN_RELIEF_M {d(tip_relief.MIN_RELIEF_M)}",
              f"#define GP_MAX_RELIEF_M {d(tip_relief.MAX_RELIEF_M)}",
              f"#define GP_MAX_RELIEF_SLOPE {d(tip_relief.MAX_RELIEF_SLOPE)}",
              f"#define GP_RELIEF_SLOPE_SLACK {d(tip_relief._SLOPE_SLACK)}",
              f"#define GP_N_RELIEF_SHAPES {len(tip_relief.RELIEF_SHAPES)}",
              "static const char *const GP_RELIEF_SHAPES[GP_N_RELIEF_SHAPES] = {"
              + ", ".join(_c_text(s) for s in tip_relief.RELIEF_SHAPES) + "};",
              f"#define GP_PARABOLIC_SHAPE {tip_relief.RELIEF_SHAPES.index('parabolic')}", ""]
    fields = _slave_module("GearPair").PRESET_FIELD_PARAMETERS
    lines += ["/* the FMU parameter that sets each Preset field (the GearPair slave's PRESET_FIELD_PARAMETERS, from",
              " * its PRESET_PARAMETERS): refusals of a field are named by the parameter (parameter_message) */",
              f"#define GP_N_FIELD_PARAMETERS {len(fields)}",
              "static const char *const GP_FIELD_PATH[GP_N_FIELD_PARAMETERS] = {"]
    lines += [f"    {_c_text('.'.join(path))}," for path in fields]
    lines += ["};", "static const char *const GP_FIELD_PARAMETER[GP_N_FIELD_PARAMETERS] = {"]
    lines += [f"    {_c_text(name)}," for name in fields.values()]
    lines += ["};", "", "#endif", ""]
    return "\n".join(lines)


def _slave_module(name: str):
    """The pythonfmu slave script ``gearte_build/slaves/<name>.py`` as a module (its tables; the slave
    class is not instantiated)."""
    import importlib.util

    from gearte_build.build import SLAVE_SRC

    spec = importlib.util.spec_from_file_location(f"_gearte_slave_{name}", SLAVE_SRC / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
