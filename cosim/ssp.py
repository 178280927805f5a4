"""`GearRig.ssp`: the rig's System Structure and Parameterization package, written and read here.

The SSD inside ``GearRig.ssp`` is the ONE description of the rig's topology: which FMUs
(``resources/*.fmu``), how they are connected, and the parameter values bound to them. Three hosts
read it: the project's own master (`cosim.master`, through :func:`read_ssp`), libcosim
(``CosimExecution.from_ssp_file``) and ecos (``ecos simulate --path GearRig.ssp``).

Rig topology (component names are part of the SSD)::

    motor (ServoMotor.fmu)  tau       -> gear.tau_in
    brake (PowderBrake.fmu) tau       -> gear.tau_load
    gear  (GearPair.fmu)    omega_in  -> motor.omega
    gear                    omega_out -> brake.omega

The SSD is written with exactly the prefixes ``ssd:``, ``ssc:``, ``ssv:`` and ``osp:`` (libcosim and
ecos match on the prefixed names), the parameter values inline in each component's
``ssd:ParameterBindings`` as one ``ssv:ParameterSet`` named ``initialValues`` (libcosim applies a
component's first set by default; ecos applies it with ``--parameterSet initialValues``), and the
OSP ``FixedStepAlgorithm`` annotation (``baseStepSize`` :data:`RIG_STEP_S` = 1e-4 s) in
``ssd:DefaultExperiment``.

The default experiment (:data:`RIG_DEFAULT`, the one place for its values) is a loaded, periodic
case that hosts can cross-check: preset rig, healthy, 600 rpm, 10 N·m on the output shaft, 0 to
0.5 s at 1e-4 s. Under 10 N·m the mesh stays in contact throughout and TE settles to a periodic
steady state; after the settle time (0.2 s) the rest of the run (0.3 s) is one revolution of the
150-tooth gear (three of the pinion), so TE RMS and mean over it are a whole period of every
shaft-rate excitation. A light load would not do: at the residual drag alone the teeth separate and
rattle through the backlash, a chaotic regime in which correct hosts part by tens of percent.

The same values also travel as a parameter set file, ``resources/GearRig.ssv`` (:data:`SSV_NAME`,
``"component.variable"`` names, no Strings), for hosts that apply a parameter set but neither the
SSD's inline bindings nor String parameters, such as FMPy's SSP runner. FMPy's ``simulate_ssp``
reads no experiment from the SSP (it defaults to 1 s at 10 ms steps, at which the rig's coupling
is silently wrong), so the step must be passed::

    from fmpy.ssp.ssd import read_ssv
    from fmpy.ssp.simulation import simulate_ssp
    simulate_ssp("GearRig.ssp", stop_time=0.5, step_size=1e-4,
                 parameter_set=read_ssv("GearRig.ssp", resource="resources/GearRig.ssv"))

The ``.ssv`` carries the experiment too (an ``org.gearte.rig`` annotation, read back by
:func:`read_ssv_experiment`, and its description names the step). String parameters go there as
their Integer/Enumeration alternatives (GearPair's ``preset`` -> ``preset_id``, ``fault`` ->
``fault_class`` / ``fault_severity`` / ``fault_tooth`` by ``gearte_physics.faults.fault_class_form``,
numbered as in the FMU's own ``<TypeDefinitions>``; every rig fault has one, bit for bit the same
result); a fault only expressible as text (JSON) is left out of that file, which says so in its
description. The file is not referenced from the SSD (hosts that apply the inline bindings would
otherwise see the fault twice).

Public functions: :func:`build_ssp` (called by ``build_fmu.py``), :func:`rig_topology`,
:func:`write_ssp`, :func:`write_ssp_variant` (same FMUs, other parameter values: scenario runs in
libcosim or ecos), :func:`read_ssp` / :func:`read_ssd`, :func:`read_ssv_experiment` and
:func:`extract_ssp`.
"""

from __future__ import annotations

import atexit
import math
import os
import shutil
import tempfile
import threading
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterable, Mapping, Union

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
GEARTE_NS = "urn:gearte:ssp:rig:1"
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
GEARTE_ANNOTATION_TYPE = "org.gearte.rig"
PARAMETER_SET_NAME = "initialValues"
SSD_NAME = "SystemStructure.ssd"
SSV_NAME = "resources/GearRig.ssv"
SSP_NAME = "GearRig.ssp"
FMU_MIME = "application/x-fmu-sharedlibrary"

_NS = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS, "osp": OSP_NS, "gearte": GEARTE_NS}
for _prefix, _uri in _NS.items():
    ET.register_namespace(_prefix, _uri)

Value = Union[bool, int, float, str]
TYPES = ("Real", "Integer", "Boolean", "String")

# The rig: component name -> FMU file, and the connections (start element.connector -> end ...).
RIG_COMPONENTS = (("motor", "ServoMotor.fmu"), ("brake", "PowderBrake.fmu"), ("gear", "GearPair.fmu"))
RIG_CONNECTIONS = (
    ("motor", "tau", "gear", "tau_in"),
    ("brake", "tau", "gear", "tau_load"),
    ("gear", "omega_in", "motor", "omega"),
    ("gear", "omega_out", "brake", "omega"),
)
RIG_STEP_S = 1e-4


@dataclass(frozen=True)
class RigExperiment:
    """The default experiment of ``GearRig.ssp`` (:data:`RIG_DEFAULT`): bound values and times."""

    preset: str = "rig"
    fault: str = "healthy"
    speed_rpm: float = 600.0          # input shaft, rpm: the paper's rated speed
    load_Nm: float = 10.0             # brake torque on the output shaft, N·m: mesh in contact throughout
    start_time_s: float = 0.0
    stop_time_s: float = 0.5          # settle + one revolution of the 150-tooth gear at 200 rpm
    step_s: float = RIG_STEP_S
    settle_s: float = 0.2             # where a cross-check window starts (the start-up has decayed)


#: The default experiment of GearRig.ssp: what its SSD, its .ssv and the documented host calls use
#: (docs/rig.md says why: a loaded, periodic case that hosts can cross-check).
RIG_DEFAULT = RigExperiment()


@dataclass(frozen=True)
class Connector:
    """One variable of a component as the SSD lists it (kind: input, output or parameter)."""

    name: str
    kind: str
    type: str = "Real"
    unit: str | None = None


@dataclass(frozen=True)
class Component:
    """One FMU in the system: its SSD name, its source inside the SSP, connectors, bound values."""

    name: str
    source: str
    connectors: tuple[Connector, ...] = ()
    parameters: Mapping[str, Value] = field(default_factory=dict)

    def connector(self, name: str) -> Connector | None:
        for c in self.connectors:
            if c.name == name:
                return c
        return None


@dataclass(frozen=True)
class Connection:
    """``start_element.start_connector`` (an output) feeds ``end_element.end_connector`` (an input)."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str


@dataclass(frozen=True)
class SystemTopology:
    """Everything an SSD says: components (in document order), connections, the experiment."""

    name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    step_s: float = RIG_STEP_S
    start_time_s: float = 0.0
    stop_time_s: float | None = None

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(f"no component named {name!r} in system {self.name!r}")

    def parameter_values(self) -> dict[str, Value]:
        """All bound values as ``{"component.variable": value}``."""
        return {f"{c.name}.{k}": v for c in self.components for k, v in c.parameters.items()}

    def with_parameters(self, values: Mapping[str, Value]) -> "SystemTopology":
        """A copy with values changed or added; keys are ``"component.variable"``.

        A new value takes the type of the connector already listed for it (a bound parameter or an
        input); a variable not listed yet is added as a parameter connector typed from the value.
        """
        per_comp: dict[str, dict[str, Value]] = {}
        for key, value in values.items():
            comp, _, var = key.partition(".")
            if not var:
                raise ValueError(f"parameter names must be 'component.variable', got {key!r}")
            self.component(comp)  # KeyError for an unknown component
            per_comp.setdefault(comp, {})[var] = value
        comps = []
        for c in self.components:
            new = per_comp.get(c.name)
            if not new:
                comps.append(c)
                continue
            params = dict(c.parameters)
            connectors = list(c.connectors)
            for var, value in new.items():
                conn = c.connector(var)
                if conn is None:
                    conn = Connector(var, "parameter", _type_of(value))
                    connectors.append(conn)
                elif conn.kind == "output":
                    raise ValueError(f"{c.name}.{var} is an output and cannot be given a value")
                params[var] = coerce(value, conn.type, f"{c.name}.{var}")
            comps.append(replace(c, connectors=tuple(connectors), parameters=params))
        return replace(self, components=tuple(comps))


def _type_of(value: Value) -> str:
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    if isinstance(value, float):
        return "Real"
    if isinstance(value, str):
        return "String"
    raise ValueError(f"parameter values must be bool, int, float or str, got {value!r}")


def coerce(value: Value, type_name: str, name: str = "value") -> Value:
    """Convert ``value`` to the Python type of an FMI ``type_name`` (ValueError if impossible)."""
    try:
        if type_name == "Real":
            if isinstance(value, (bool, str)):
                raise TypeError
            out = float(value)
            if not math.isfinite(out):
                raise TypeError
            return out
        if type_name == "Integer":
            if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
                raise TypeError
            return int(value)
        if type_name == "Boolean":
            if isinstance(value, str):
                if value.lower() in ("true", "1"):
                    return True
                if value.lower() in ("false", "0"):
                    return False
                raise TypeError
            if isinstance(value, float) and value not in (0.0, 1.0):
                raise TypeError
            return bool(value)
        if type_name == "String":
            if not isinstance(value, str):
                raise TypeError
            return value
    except (TypeError, ValueError, OverflowError):
        pass
    else:
        raise ValueError(f"type of {name} must be one of {TYPES}, got {type_name!r}")
    raise ValueError(f"{name} must be a finite {type_name} value, got {value!r}")


def _format(value: Value, type_name: str) -> str:
    if type_name == "Real":
        return repr(float(value))
    if type_name == "Boolean":
        return "true" if value else "false"
    if type_name == "Integer":
        return str(int(value))
    return str(value)


# ---------------------------------------------------------------------------------------- writing


def _q(prefix: str, tag: str) -> str:
    return f"{{{_NS[prefix]}}}{tag}"


def topology_to_ssd(topology: SystemTopology) -> bytes:
    """The SSD document (UTF-8 bytes) for a topology."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": topology.name, "generationTool": "gearte"})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": topology.name})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    for comp in topology.components:
        el = ET.SubElement(elements, _q("ssd", "Component"),
                           {"name": comp.name, "type": FMU_MIME, "source": comp.source})
        conns = ET.SubElement(el, _q("ssd", "Connectors"))
        for c in comp.connectors:
            ce = ET.SubElement(conns, _q("ssd", "Connector"), {"name": c.name, "kind": c.kind})
            ET.SubElement(ce, _q("ssc", c.type), {"unit": c.unit} if c.unit and c.type == "Real" else {})
        if comp.parameters:
            bindings = ET.SubElement(el, _q("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
            values = ET.SubElement(binding, _q("ssd", "ParameterValues"))
            pset = ET.SubElement(values, _q("ssv", "ParameterSet"),
                                 {"version": "1.0", "name": PARAMETER_SET_NAME})
            params = ET.SubElement(pset, _q("ssv", "Parameters"))
            for name, value in comp.parameters.items():
                conn = comp.connector(name)
                type_name = conn.type if conn is not None else _type_of(value)
                pe = ET.SubElement(params, _q("ssv", "Parameter"), {"name": name})
                attrs = {"value": _format(value, type_name)}
                if type_name == "Real" and conn is not None and conn.unit:
                    attrs["unit"] = conn.unit
                ET.SubElement(pe, _q("ssv", type_name), attrs)
    connections = ET.SubElement(system, _q("ssd", "Connections"))
    for c in topology.connections:
        ET.SubElement(connections, _q("ssd", "Connection"), {
            "startElement": c.start_element, "startConnector": c.start_connector,
            "endElement": c.end_element, "endConnector": c.end_connector})
    # every unit a Real connector refers to
    units = sorted({c.unit for comp in topology.components for c in comp.connectors
                    if c.unit and c.type == "Real"})
    if units:
        ue = ET.SubElement(root, _q("ssd", "Units"))
        for u in units:
            unit = ET.SubElement(ue, _q("ssc", "Unit"), {"name": u})
            ET.SubElement(unit, _q("ssc", "BaseUnit"), _base_unit(u))
    exp_attrs = {"startTime": repr(float(topology.start_time_s))}
    if topology.stop_time_s is not None:
        exp_attrs["stopTime"] = repr(float(topology.stop_time_s))
    exp = ET.SubElement(root, _q("ssd", "DefaultExperiment"), exp_attrs)
    ann = ET.SubElement(ET.SubElement(exp, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                        {"type": OSP_ANNOTATION_TYPE})
    alg = ET.SubElement(ann, _q("osp", "Algorithm"))
    ET.SubElement(alg, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": repr(float(topology.step_s))})
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _enumerations(md_xml: bytes) -> tuple[dict[str, list[str]], dict[str, str]]:
    """({declared type: item names by value}, {Enumeration variable: declared type}) of a model description."""
    root = ET.fromstring(md_xml)
    types = {}
    for st in root.findall("TypeDefinitions/SimpleType"):
        items = st.findall("Enumeration/Item")
        if items:
            names = {int(i.get("value")): i.get("name") for i in items}
            types[st.get("name")] = [names[k] for k in sorted(names)]
    variables = {sv.get("name"): sv.find("Enumeration").get("declaredType")
                 for sv in root.findall("ModelVariables/ScalarVariable") if sv.find("Enumeration") is not None}
    return types, variables


def _string_alternatives(name: str, value: str, enums) -> dict[str, Value] | None:
    """The Integer/Enumeration alternative of a String parameter (None if there is none)."""
    types, variables = enums
    if name == "preset" and "preset_id" in variables:
        items = types[variables["preset_id"]]
        return {"preset_id": items.index(value)} if value in items else None
    if name == "fault" and "fault_class" in variables:
        from gearte_physics.faults import fault_class_form   # the one mapping (FAULT_CLASS_FORMS)

        items = types[variables["fault_class"]]
        form = fault_class_form(value)    # ValueError for a text that is no fault (never left out silently)
        if form is None or form[0] not in items[1:]:
            return None
        word, severity_pct, tooth = form
        return {"fault_class": items.index(word), "fault_severity": float(severity_pct), "fault_tooth": tooth}
    return None


def topology_to_ssv(topology: SystemTopology, model_descriptions: Mapping[str, bytes]) -> bytes:
    """The parameter set file (:data:`SSV_NAME`) of a topology: every bound value, Strings replaced by
    their Integer/Enumeration alternatives (``model_descriptions``: component source -> its FMU's
    modelDescription.xml)."""
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": PARAMETER_SET_NAME})
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    left_out = []
    for comp in topology.components:
        enums = _enumerations(model_descriptions[comp.source]) if comp.source in model_descriptions else ({}, {})
        for name, value in comp.parameters.items():
            conn = comp.connector(name)
            type_name = conn.type if conn is not None else _type_of(value)
            values = {name: (value, type_name)}
            if type_name == "String":
                try:
                    alt = _string_alternatives(name, str(value), enums)
                except ValueError as exc:
                    raise ValueError(f"{comp.name}.{name}: {exc}") from None
                if alt is None:
                    left_out.append(f"{comp.name}.{name}={value!r}")
                    continue
                values = {k: (v, "Integer" if isinstance(v, int) else "Real") for k, v in alt.items()}
            for var, (v, t) in values.items():
                pe = ET.SubElement(params, _q("ssv", "Parameter"), {"name": f"{comp.name}.{var}"})
                attrs = {"value": _format(v, t)}
                if t == "Real" and conn is not None and conn.unit and var == name:
                    attrs["unit"] = conn.unit
                ET.SubElement(pe, _q("ssv", t), attrs)
    step = repr(float(topology.step_s))
    description = (f"{topology.name}'s values without Strings; run it at a fixed step of {step} s "
                   f"(FMPy: simulate_ssp(..., step_size={step}))")
    if left_out:
        description += "; left out (no non-String form): " + ", ".join(left_out)
    root.set("description", description)
    # the experiment, for hosts that take it from the parameter set (FMPy's runner takes none: pass it)
    exp = {"startTime": repr(float(topology.start_time_s)), "stepSize": step}
    if topology.stop_time_s is not None:
        exp["stopTime"] = repr(float(topology.stop_time_s))
    ann = ET.SubElement(ET.SubElement(root, _q("ssv", "Annotations")), _q("ssc", "Annotation"),
                        {"type": GEARTE_ANNOTATION_TYPE})
    ET.SubElement(ann, _q("gearte", "Experiment"), exp)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def read_ssv_experiment(ssp_path: os.PathLike | str) -> dict[str, float]:
    """The experiment written into an SSP's :data:`SSV_NAME`: ``{"start_time_s", "stop_time_s",
    "step_s"}`` (s; ``stop_time_s`` absent when the SSD has no stop time). ValueError if it has none."""
    with zipfile.ZipFile(ssp_path) as z:
        root = ET.fromstring(z.read(SSV_NAME))
    el = root.find(f"ssv:Annotations/ssc:Annotation[@type='{GEARTE_ANNOTATION_TYPE}']/gearte:Experiment", _NS)
    if el is None or el.get("stepSize") is None:
        raise ValueError(f"{Path(ssp_path).name}: {SSV_NAME} carries no {GEARTE_ANNOTATION_TYPE} experiment")
    out = {"start_time_s": float(el.get("startTime", 0.0)), "step_s": float(el.get("stepSize"))}
    if el.get("stopTime") is not None:
        out["stop_time_s"] = float(el.get("stopTime"))
    return out


def _fmu_model_description(fmu: bytes | os.PathLike | str) -> bytes:
    import io

    src = io.BytesIO(fmu) if isinstance(fmu, bytes) else fmu
    with zipfile.ZipFile(src) as z:
        return z.read("modelDescription.xml")


# SSP ssc:BaseUnit attributes of each unit name, filled from the FMUs' own <UnitDefinitions> (the
# one place a unit is defined) when a topology is built from FMUs; a unit seen only in an SSD keeps
# the exponents that SSD gave it.
_BASE_UNITS: dict[str, dict[str, str]] = {}
_BASE_KEYS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _base_unit(unit: str) -> dict[str, str]:
    return dict(_BASE_UNITS.get(unit, {}))


def _remember_units(md) -> None:
    for u in getattr(md, "unitDefinitions", None) or []:
        b = u.baseUnit
        if b is None:
            continue
        attrs = {k: str(int(getattr(b, k))) for k in _BASE_KEYS if getattr(b, k, 0)}
        if getattr(b, "factor", 1.0) not in (None, 1.0):
            attrs["factor"] = repr(float(b.factor))
        if getattr(b, "offset", 0.0) not in (None, 0.0):
            attrs["offset"] = repr(float(b.offset))
        _BASE_UNITS.setdefault(u.name, attrs)


def _entry(name: str, compress_type: int = zipfile.ZIP_DEFLATED) -> zipfile.ZipInfo:
    """A zip entry with a fixed timestamp and mode: the same FMUs and bindings give the same SSP bytes
    (no build time inside)."""
    from gearte_export import ZIP_DATE   # the FMUs' own entry date: one place for it

    info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
    info.external_attr, info.create_system, info.compress_type = 0o100644 << 16, 3, compress_type
    return info


def write_ssp(topology: SystemTopology, fmu_files: Mapping[str, os.PathLike | str],
              out_path: os.PathLike | str) -> Path:
    """Write ``out_path`` (.ssp zip): the SSD plus each component's FMU under its ``source``.

    ``fmu_files`` maps a component's ``source`` (e.g. ``"resources/GearPair.fmu"``) to the FMU file.
    Written to a temporary name then renamed, so a reader never sees half a file; the entries carry
    no timestamp of the build, so the same inputs give the same bytes.
    """
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    ssd = topology_to_ssd(topology)
    tmp = out_path.with_name(f".{out_path.name}.{os.getpid()}.tmp")
    mds = {}
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
            z.writestr(_entry(SSD_NAME), ssd)
            for comp in topology.components:
                if comp.source not in fmu_files:
                    raise ValueError(f"no FMU file given for {comp.source!r} (component {comp.name!r})")
                z.writestr(_entry(comp.source, zipfile.ZIP_STORED), Path(fmu_files[comp.source]).read_bytes())
                mds[comp.source] = _fmu_model_description(fmu_files[comp.source])
            z.writestr(_entry(SSV_NAME), topology_to_ssv(topology, mds))
        os.replace(tmp, out_path)
    except BaseException as exc:  # a full disk, an interrupt: no partial file stays behind
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and exc.filename is None:
            raise OSError(exc.errno, exc.strerror or str(exc), str(out_path)) from None
        raise
    return out_path


def _connectors_from_fmu(fmu_path: os.PathLike | str, parameters: Iterable[str]) -> tuple[Connector, ...]:
    from fmpy import read_model_description

    md = read_model_description(str(fmu_path))
    _remember_units(md)
    wanted = set(parameters)
    out = []
    for v in md.modelVariables:
        if v.causality in ("input", "output") or (v.causality == "parameter" and v.name in wanted):
            if v.type not in TYPES:
                continue
            out.append(Connector(v.name, v.causality, v.type, getattr(v, "unit", None) or
                                 (v.declaredType.unit if getattr(v, "declaredType", None) else None)))
    missing = wanted - {c.name for c in out} - {v.name for v in md.modelVariables}
    if missing:
        raise ValueError(f"{Path(fmu_path).name} has no variables named {sorted(missing)}")
    return tuple(out)


#: The rig's drag at zero brake excitation (N·m at the output shaft): powder remanence of the brake,
#: seals and output bearings, assumed about 1 % of the rating of a brake sized for the rig. A real rig
#: is never unloaded; without it a "0 N·m" run would carry no mesh load, and its TE and vibration
#: would be identically zero. It is an assumption that the elastic TE at "0 N·m" scales with: a
#: scenario parameter (`residual_drag_Nm` of `default_rig_parameters`, `cosim.rig.simulate_rig` and
#: the batch grid key of the same name) with this default, so a grid can sweep it.
RIG_RESIDUAL_DRAG_NM = 0.3

#: Communication steps the rig accepts, s: the Gauss-Seidel coupling of motor, brake and gear is
#: stable up to 1 ms (a 10 ms step diverges in the first step at 600 rpm); 1 µs is a floor against
#: typos that would take hours.
RIG_STEP_RANGE_S = (1e-6, 1e-3)
#: why the rig's step has its upper bound, told with the range wherever a step is refused
RIG_STEP_LIMIT_REASON = "the rig's coupling diverges at larger steps"


def default_rig_parameters(preset: str = "rig", fault: str = "healthy", speed_rpm: float = 600.0,
                           load_Nm: float = 0.0, ratio: float | None = None,
                           residual_drag_Nm: float = RIG_RESIDUAL_DRAG_NM) -> dict[str, Value]:
    """The SSD's parameter values for a rig run (keys ``"component.variable"``).

    ``ratio`` = Z1/Z2 of the preset (the pinion torque that balances ``load_Nm`` at the output shaft
    is ``load_Nm * ratio``); looked up from the preset when not given (1/3 for "rig").
    ``residual_drag_Nm`` (N·m, >= 0) is the brake's drag at zero excitation, added to ``load_Nm``:
    the "0 N·m" load made explicit (default `RIG_RESIDUAL_DRAG_NM`).
    """
    if not (math.isfinite(residual_drag_Nm) and residual_drag_Nm >= 0.0):
        raise ValueError(f"residual_drag_Nm must be >= 0 N·m, got {residual_drag_Nm}")
    if not (math.isfinite(speed_rpm) and speed_rpm > 0.0):
        raise ValueError(f"speed_rpm must be > 0, got {speed_rpm}")
    if not (math.isfinite(load_Nm) and load_Nm >= 0.0):
        raise ValueError(f"load_Nm must be >= 0, got {load_Nm}")
    if ratio is None:
        ratio = preset_ratio(preset)
    limits = rig_load_limits(ratio, residual_drag_Nm)
    if limits is not None:
        limit, brake_max, motor_max = limits
        if load_Nm > limit:
            raise ValueError(f"load_Nm must be <= {limit:g} N·m (brake {brake_max:g} N·m; servo torque "
                             f"limit {motor_max:g} N·m at ratio Z1/Z2 = {ratio:.4g}, less the residual drag "
                             f"{residual_drag_Nm:g} N·m), got {load_Nm}")
        if residual_drag_Nm > brake_max:
            raise ValueError(f"residual_drag_Nm must be <= {brake_max:g} N·m (the brake's rating), "
                             f"got {residual_drag_Nm}")
    omega_in = speed_rpm * 2.0 * math.pi / 60.0
    return {
        "gear.preset": preset,
        "gear.fault": fault,
        "gear.omega_in_start": omega_in,
        # the rig's accelerometer sits on the housing: integrate the housing chain (bearing forces ->
        # housing modes -> accelerometer -> anti-aliasing filter) so `a_housing` is what a DAQ samples
        "gear.housing": 1,
        "motor.speed_rpm": float(speed_rpm),
        "motor.tau_start_Nm": (float(load_Nm) + float(residual_drag_Nm)) * ratio,
        "brake.torque_Nm": float(load_Nm),
        "brake.residual_torque_Nm": float(residual_drag_Nm),
    }


def rig_load_limits(ratio: float, residual_drag_Nm: float) -> tuple[float, float, float] | None:
    """(the largest load in N·m, the brake's rating, the servo's torque limit) at ratio Z1/Z2 and the
    residual drag: the brake's rating, or the servo's limit over the ratio less the drag (the servo also
    carries the drag at the start), whichever is lower. None without the physics package."""
    try:
        from gearte_physics.powder_brake import PowderBrakeParameters
        from gearte_physics.servo_motor import ServoMotorParameters
    except ImportError:  # pragma: no cover - part of the project; the FMUs then report it
        return None
    brake_max = PowderBrakeParameters().torque_max_Nm
    motor_max = ServoMotorParameters().torque_limit_Nm
    return min(brake_max, motor_max / ratio - residual_drag_Nm), brake_max, motor_max


def preset_ratio(preset: str) -> float:
    """Z1/Z2 of a preset (pinion teeth over gear teeth)."""
    try:
        from gearte_physics.presets import get_preset
    except ImportError:  # pragma: no cover - the presets module is part of the project
        return {"rig": 50.0 / 150.0}.get(preset, 50.0 / 150.0)
    pair = get_preset(preset).pair
    return pair.pinion.teeth / pair.gear.teeth


def default_ssp_parameters() -> dict[str, Value]:
    """The bound values of ``GearRig.ssp``'s default experiment (:data:`RIG_DEFAULT`)."""
    d = RIG_DEFAULT
    return default_rig_parameters(d.preset, d.fault, d.speed_rpm, d.load_Nm)


def rig_topology(fmu_dir: os.PathLike | str, parameters: Mapping[str, Value] | None = None,
                 stop_time_s: float | None = RIG_DEFAULT.stop_time_s,
                 step_s: float = RIG_DEFAULT.step_s) -> SystemTopology:
    """The rig's topology with connectors read from the FMUs in ``fmu_dir``.

    ``parameters`` (``"component.variable"`` keys) default to :func:`default_ssp_parameters`.
    """
    fmu_dir = Path(fmu_dir)
    values = dict(default_ssp_parameters() if parameters is None else parameters)
    per_comp: dict[str, dict[str, Value]] = {}
    for key, value in values.items():
        comp, _, var = key.partition(".")
        per_comp.setdefault(comp, {})[var] = value
    comps = []
    for name, fmu in RIG_COMPONENTS:
        path = fmu_dir / fmu
        if not path.exists():
            raise FileNotFoundError(f"{path} is missing: build the FMUs first (python build_fmu.py)")
        params = per_comp.get(name, {})
        connectors = _connectors_from_fmu(path, params)
        comp = Component(name, f"resources/{fmu}", connectors, {})
        typed = {}
        for var, value in params.items():
            conn = comp.connector(var)
            if conn is None:
                raise ValueError(f"{fmu} has no parameter or input named {var!r}")
            typed[var] = coerce(value, conn.type, f"{name}.{var}")
        comps.append(replace(comp, parameters=typed))
    unknown = set(per_comp) - {n for n, _ in RIG_COMPONENTS}
    if unknown:
        raise ValueError(f"the rig has components {[n for n, _ in RIG_COMPONENTS]}, got {sorted(unknown)}")
    conns = tuple(Connection(*c) for c in RIG_CONNECTIONS)
    return SystemTopology("GearRig", tuple(comps), conns, step_s=step_s, stop_time_s=stop_time_s)


def build_ssp(out_dir: os.PathLike | str, parameters: Mapping[str, Value] | None = None) -> Path:
    """Write ``out_dir/GearRig.ssp`` from the FMUs already built in ``out_dir`` (build_fmu.py's hook).

    Default bindings and experiment: :data:`RIG_DEFAULT` (preset rig, healthy, 600 rpm, 10 N·m,
    0 to 0.5 s at 1e-4 s: a loaded, periodic case that hosts can cross-check).
    """
    out_dir = Path(out_dir)
    topo = rig_topology(out_dir, parameters, stop_time_s=RIG_DEFAULT.stop_time_s, step_s=RIG_DEFAULT.step_s)
    topo = replace(topo, start_time_s=RIG_DEFAULT.start_time_s)
    files = {f"resources/{fmu}": out_dir / fmu for _, fmu in RIG_COMPONENTS}
    return write_ssp(topo, files, out_dir / SSP_NAME)


def write_ssp_variant(src_ssp: os.PathLike | str, out_path: os.PathLike | str,
                      parameters: Mapping[str, Value] | None = None, *,
                      stop_time_s: float | None = None, step_s: float | None = None) -> Path:
    """Copy ``src_ssp`` to ``out_path`` with other parameter values (``"component.variable"`` keys).

    The FMUs are copied unchanged; only the SSD's bindings (and optionally the experiment's stop
    time and base step) change. Use it to run scenarios in libcosim or ecos.
    """
    topo = read_ssp(src_ssp)
    if parameters:
        topo = _with_connectors_for(topo, src_ssp, parameters).with_parameters(parameters)
    if stop_time_s is not None:
        topo = replace(topo, stop_time_s=float(stop_time_s))
    if step_s is not None:
        topo = replace(topo, step_s=float(step_s))
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(f".{out_path.name}.{os.getpid()}.tmp")
    try:
        with zipfile.ZipFile(src_ssp) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
            zout.writestr(SSD_NAME, topology_to_ssd(topo))
            mds = {c.source: _fmu_model_description(zin.read(c.source)) for c in topo.components
                   if c.source in zin.namelist()}
            zout.writestr(SSV_NAME, topology_to_ssv(topo, mds))
            for info in zin.infolist():
                if info.filename not in (SSD_NAME, SSV_NAME):
                    zout.writestr(info, zin.read(info.filename))
        os.replace(tmp, out_path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out_path


def _with_connectors_for(topo: SystemTopology, ssp_path, values: Mapping[str, Value]) -> SystemTopology:
    """Add a typed connector (from the FMU's model description) for each value not listed yet."""
    missing: dict[str, list[str]] = {}
    for key in values:
        comp, _, var = key.partition(".")
        try:
            if var and topo.component(comp).connector(var) is None:
                missing.setdefault(comp, []).append(var)
        except KeyError:
            pass  # with_parameters reports the unknown component
    if not missing:
        return topo
    _, fmus = extract_ssp(ssp_path)
    comps = []
    for c in topo.components:
        if c.name in missing:
            have = {x.name for x in c.connectors}
            extra = [x for x in _connectors_from_fmu(fmus[c.name], missing[c.name])
                     if x.name in missing[c.name] and x.name not in have]
            unknown = set(missing[c.name]) - {x.name for x in extra}
            if unknown:
                raise ValueError(f"{c.name} ({Path(c.source).name}) has no parameter or input named "
                                 f"{sorted(unknown)}")
            c = replace(c, connectors=c.connectors + tuple(extra))
        comps.append(c)
    return replace(topo, components=tuple(comps))


# ---------------------------------------------------------------------------------------- reading


def _parse_value(type_el: ET.Element, type_name: str, name: str) -> Value:
    raw = type_el.get("value")
    if raw is None:
        raise ValueError(f"SSD parameter {name} has no value attribute")
    if type_name == "Real":
        return float(raw)
    if type_name == "Integer":
        return int(raw)
    if type_name == "Boolean":
        return coerce(raw, "Boolean", name)
    return raw


def read_ssd(source: bytes | str | os.PathLike) -> SystemTopology:
    """Parse an SSD (bytes of the document, or a path to a ``.ssd`` file) into a topology."""
    if isinstance(source, (bytes, bytearray)):
        root = ET.fromstring(source)
    else:
        root = ET.parse(source).getroot()
    if root.tag != _q("ssd", "SystemStructureDescription"):
        raise ValueError(f"not an SSD: root element is {root.tag}")
    system = root.find("ssd:System", _NS)
    if system is None:
        raise ValueError("SSD has no ssd:System")
    comps = []
    for el in system.findall("ssd:Elements/ssd:Component", _NS):
        name = el.get("name")
        connectors = []
        for ce in el.findall("ssd:Connectors/ssd:Connector", _NS):
            type_name = next((t for t in TYPES if ce.find(f"ssc:{t}", _NS) is not None), "Real")
            type_el = ce.find(f"ssc:{type_name}", _NS)
            unit = type_el.get("unit") if type_el is not None else None
            connectors.append(Connector(ce.get("name"), ce.get("kind"), type_name, unit))
        params: dict[str, Value] = {}
        for pset in el.findall("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                               "ssv:ParameterSet", _NS):
            if params:  # the first set is the default one (as libcosim does)
                break
            for pe in pset.findall("ssv:Parameters/ssv:Parameter", _NS):
                for t in TYPES:
                    te = pe.find(f"ssv:{t}", _NS)
                    if te is not None:
                        pname = pe.get("name")
                        params[pname] = _parse_value(te, t, f"{name}.{pname}")
                        break
        comps.append(Component(name, el.get("source"), tuple(connectors), params))
    conns = tuple(
        Connection(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
        for c in system.findall("ssd:Connections/ssd:Connection", _NS))
    names = {c.name for c in comps}
    for c in conns:
        for el in (c.start_element, c.end_element):
            if el not in names:
                raise ValueError(f"SSD connection refers to unknown component {el!r}")
    for ue in root.findall("ssd:Units/ssc:Unit", _NS):
        base = ue.find("ssc:BaseUnit", _NS)
        if ue.get("name") and base is not None:
            _BASE_UNITS.setdefault(ue.get("name"), dict(base.attrib))
    step_s, start, stop = RIG_STEP_S, 0.0, None
    exp = root.find("ssd:DefaultExperiment", _NS)
    if exp is not None:
        start = float(exp.get("startTime", 0.0))
        stop = float(exp.get("stopTime")) if exp.get("stopTime") is not None else None
        fsa = exp.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", _NS)
        if fsa is not None and fsa.get("baseStepSize"):
            step_s = float(fsa.get("baseStepSize"))
    return SystemTopology(system.get("name") or root.get("name"), tuple(comps), conns,
                          step_s=step_s, start_time_s=start, stop_time_s=stop)


def read_ssp(ssp_path: os.PathLike | str) -> SystemTopology:
    """The topology described by the SSD inside an ``.ssp`` file."""
    with zipfile.ZipFile(ssp_path) as z:
        return read_ssd(z.read(SSD_NAME))


_extract_lock = threading.Lock()
_extract_cache: dict[tuple[str, int, int], Path] = {}
_extract_root: Path | None = None


def _cleanup_extracted() -> None:
    if _extract_root is not None:
        shutil.rmtree(_extract_root, ignore_errors=True)


def extract_ssp(ssp_path: os.PathLike | str) -> tuple[SystemTopology, dict[str, Path]]:
    """Topology and each component's FMU file, extracted once per process (cached by mtime/size).

    Returns ``(topology, {component name: path to its .fmu})``. The extraction folder is removed
    when the process exits.
    """
    global _extract_root
    ssp_path = Path(ssp_path).resolve()
    st = ssp_path.stat()
    key = (str(ssp_path), st.st_mtime_ns, st.st_size)
    topo = read_ssp(ssp_path)
    with _extract_lock:
        folder = _extract_cache.get(key)
        if folder is None or not folder.exists():
            if _extract_root is None:
                _extract_root = Path(tempfile.mkdtemp(prefix="gearte-ssp-"))
                atexit.register(_cleanup_extracted)
            folder = Path(tempfile.mkdtemp(prefix=ssp_path.stem + "-", dir=_extract_root))
            with zipfile.ZipFile(ssp_path) as z:
                for comp in topo.components:
                    z.extract(comp.source, folder)
            _extract_cache[key] = folder
    return topo, {c.name: folder / c.source for c in topo.components}
