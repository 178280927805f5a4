"""``GearRig.fmu``: the rig (ServoMotor, PowderBrake, GearPair) as one FMI 2.0 co-simulation FMU.

For tools that take a single FMU. Parameters: ``speed_rpm`` (the servo's set-point) and ``load_Nm``
(the brake's torque), as `cosim.rig.simulate_rig` takes them; outputs: the rig's channels (the
GearPair outputs of `cosim.rig.GEAR_OUTPUTS` and those of `cosim.rig.OPTIONAL_GEAR_OUTPUTS` the
GearPair FMU has, ``tau_in`` = the motor's torque, ``tau_load`` = the brake's), at the rig's step.

It is a small C FMU (``gearte_native/host/rig_fmu.c``: ``binaries/linux64/GearRig.so`` and, where every
component FMU has a win64 binary, ``binaries/win64/GearRig.dll``) with the three
FMUs of a ``GearRig.ssp`` unpacked in its resources, whichever build they are (pythonfmu or native),
and ``resources/rig.txt``: their bound values, the connections, the outputs, written here from the SSD.
It couples them as the project's master does (Gauss-Seidel in the SSD's order motor, brake, gear;
the same initialisation), so on the same FMUs it gives the master's arrays (``tests/test_rig_fmu.py``).
fmpy's container FMU was not used: it propagates every connection before stepping all components
(Jacobi), which is not the master's coupling. On the three native FMUs (``build-fmu --native``) it runs
on linux64 and win64 with no Python in the process; on the pythonfmu FMUs it is linux64 only and needs
Python in the host process (``needsExecutionTool``).

A communication step must be a whole number of rig steps (1e-4 s by default); the preset, fault and
every other value are those of the SSD it was built from (``build_rig_fmu(parameters=...)`` changes
them), the speed and load the FMU's parameters.
"""

from __future__ import annotations

import hashlib
import os
import uuid
import zipfile
from pathlib import Path
from typing import Mapping
from xml.sax.saxutils import quoteattr

from cosim.ssp import RIG_RESIDUAL_DRAG_NM, SSP_NAME, Value, extract_ssp, preset_ratio, rig_load_limits

#: file name of the one-FMU rig, written next to GearRig.ssp
FMU_NAME = "GearRig.fmu"
MODEL_IDENTIFIER = "GearRig"
#: value references of the two parameters (Real); the outputs follow from 2 on
VR_SPEED, VR_LOAD = 0, 1
#: the SSD values that follow from speed_rpm and load_Nm (rig_fmu.c computes them as
#: `cosim.ssp.default_rig_parameters` does): "component.variable" -> the kind of value
DERIVED = {"motor.speed_rpm": "rpm", "gear.omega_in_start": "rad_s", "brake.torque_Nm": "Nm",
           "motor.tau_start_Nm": "start_Nm"}
#: the servo's set-point range (rpm); the load's upper bound follows from the preset's ratio
SPEED_RANGE_RPM = (0.0, 6000.0)
_GUID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "urn:gearte:fmu:GearRig")


def binary_path(platform: str = "linux64") -> Path:
    """The committed GearRig binary for ``platform`` (``gearte_native/binaries/<platform>``)."""
    import gearte_native

    return (Path(gearte_native.__file__).resolve().parent / "binaries" / platform
            / f"{MODEL_IDENTIFIER}{gearte_native.PLATFORMS[platform]}")


def _has_binary(fmu: Path, platform: str) -> bool:
    """Whether the FMU at ``fmu`` carries a binary for ``platform`` (its model identifier's)."""
    import gearte_native
    from fmpy import read_model_description

    name = read_model_description(str(fmu)).coSimulation.modelIdentifier
    with zipfile.ZipFile(fmu) as z:
        return f"binaries/{platform}/{name}{gearte_native.PLATFORMS[platform]}" in z.namelist()


def rig_channels(gear_md) -> list[tuple[str, str, object]]:
    """(channel name, component, the component's variable) of every output, in value-reference order."""
    from cosim.rig import GEAR_OUTPUTS, OPTIONAL_GEAR_OUTPUTS, TORQUE_CHANNELS

    gear_vars = {v.name: v for v in gear_md.modelVariables}
    out = [(n, "gear", gear_vars[n]) for n in GEAR_OUTPUTS]
    out += [(n, "gear", gear_vars[n]) for n in OPTIONAL_GEAR_OUTPUTS if n in gear_vars]
    for name, key in TORQUE_CHANNELS.items():
        comp, _, var = key.partition(".")
        out.append((name, comp, var))
    return out


def _value_text(var, value: Value) -> tuple[str, str]:
    if var.type == "Real":
        return "R", repr(float(value))
    if var.type in ("Integer", "Enumeration"):
        return "I", str(int(value))
    if var.type == "Boolean":
        return "B", "1" if (value is True or str(value).lower() in ("true", "1")) else "0"
    text = str(value)
    if "\n" in text or "\r" in text:
        raise ValueError(f"{var.name}: a String value for GearRig.fmu must be one line, got {text!r}")
    return "S", text


def build_rig_fmu(ssp_path: os.PathLike | str, out_path: os.PathLike | str | None = None,
                  parameters: Mapping[str, Value] | None = None) -> Path:
    """Write ``GearRig.fmu`` from ``GearRig.ssp`` (default: next to it) and return its path.

    ``parameters`` (``"component.variable"`` keys) change the SSD's bound values first, e.g.
    ``cosim.rig.rig_parameters(fault="crack")``; the speed and load they imply become the defaults of
    the FMU's ``speed_rpm`` and ``load_Nm``."""
    from fmpy import read_model_description

    ssp_path = Path(ssp_path)
    topology, fmus = extract_ssp(ssp_path)
    if parameters:
        topology = topology.with_parameters(parameters)
    out_path = Path(out_path) if out_path is not None else ssp_path.with_name(FMU_NAME)
    binary = binary_path()
    if not binary.is_file():
        raise FileNotFoundError(f"{binary} is missing (bash fmu_src/gearte_native/build.sh builds it)")
    names = [c.name for c in topology.components]
    if sorted(names) != ["brake", "gear", "motor"]:
        raise ValueError(f"{ssp_path}: GearRig.fmu needs the rig's components motor, brake, gear; got {names}")
    index = {n: i for i, n in enumerate(names)}
    mds = {n: read_model_description(str(fmus[n])) for n in names}
    var = {n: {v.name: v for v in mds[n].modelVariables} for n in names}
    values = topology.parameter_values()

    drag = float(values.get("brake.residual_torque_Nm", RIG_RESIDUAL_DRAG_NM))
    ratio = preset_ratio(str(values.get("gear.preset", "rig")))
    limits = rig_load_limits(ratio, drag)
    load_hi = limits[0] if limits is not None else float(var["brake"]["torque_Nm"].max or 50.0)
    speed = float(values.get("motor.speed_rpm", var["motor"]["speed_rpm"].start))
    load = float(values.get("brake.torque_Nm", var["brake"]["torque_Nm"].start))

    lines = [f"step_s {topology.step_s!r}", f"start_s {topology.start_time_s!r}",
             f"speed_rpm {speed!r} {SPEED_RANGE_RPM[0]!r} {SPEED_RANGE_RPM[1]!r}",
             f"load_Nm {load!r} 0.0 {load_hi!r}", f"ratio {ratio!r}", f"drag_Nm {drag!r}"]
    for n in names:
        md = mds[n]
        lines.append(f"component {n} {md.coSimulation.modelIdentifier} {md.guid}")
    for n in names:
        for name, value in topology.component(n).parameters.items():
            if f"{n}.{name}" in DERIVED:
                continue
            if name not in var[n]:
                raise ValueError(f"{ssp_path}: {n} has no variable {name!r}")
            kind, text = _value_text(var[n][name], value)
            lines.append(f"bind {index[n]} {kind} {var[n][name].valueReference} {text}")
    for key, kind in DERIVED.items():
        comp, _, name = key.partition(".")
        lines.append(f"derived {index[comp]} {var[comp][name].valueReference} {kind}")
    for c in topology.connections:
        lines.append(f"connect {index[c.end_element]} {var[c.end_element][c.end_connector].valueReference} "
                     f"{index[c.start_element]} {var[c.start_element][c.start_connector].valueReference}")
    channels = rig_channels(mds["gear"])
    resolved = []
    for name, comp, v in channels:
        v = var[comp][v] if isinstance(v, str) else v
        kind = "I" if v.type == "Integer" else "R"
        lines.append(f"output {kind} {index[comp]} {v.valueReference}")
        resolved.append((name, comp, v, kind))
    body = "\n".join(lines) + "\n"
    binaries = {f"binaries/linux64/{MODEL_IDENTIFIER}.so": binary.read_bytes()}
    win = binary_path("win64")
    if win.is_file() and all(_has_binary(fmus[n], "win64") for n in names):
        binaries[f"binaries/win64/{MODEL_IDENTIFIER}.dll"] = win.read_bytes()
    digest = hashlib.sha256(body.encode() + b"".join(binaries[k] for k in sorted(binaries))
                            + "".join(mds[n].guid for n in names).encode()).hexdigest()
    guid = "{" + str(uuid.uuid5(_GUID_NAMESPACE, digest)) + "}"
    config = f"# GearRig.fmu's rig (cosim/rig_fmu.py, from {ssp_path.name})\nguid {guid}\n" + body

    units = {"speed_rpm": var["motor"]["speed_rpm"].unit, "load_Nm": var["brake"]["torque_Nm"].unit}
    units.update({name: v.unit for name, _, v, _ in resolved})
    xml = _model_description(guid, resolved, speed, load, load_hi, topology,
                             needs_tool=any(mds[n].coSimulation.needsExecutionTool for n in names),
                             states=all(mds[n].coSimulation.canGetAndSetFMUstate for n in names),
                             serialize=all(mds[n].coSimulation.canSerializeFMUstate for n in names),
                             units=units, unit_definitions=_unit_definitions([fmus[n] for n in names],
                                                                {u for u in units.values() if u}))
    entries = {"modelDescription.xml": xml.encode(), "resources/rig.txt": config.encode(), **binaries}
    for n in names:
        with zipfile.ZipFile(fmus[n]) as inner:
            for item in inner.infolist():
                if not item.is_dir():
                    entries[f"resources/{n}/{item.filename}"] = inner.read(item)
    _write_zip(entries, out_path)
    return out_path


def _write_zip(entries: dict[str, bytes], out_path: Path) -> None:
    """The archive as the project's FMUs are written (docs/fmu.md, "FMU identity"): entries sorted,
    dated `gearte_export.ZIP_DATE`, mode 0755 for binaries and 0644 else, so the same FMUs give the
    same bytes; to a temporary name, then renamed (a reader never sees half a file)."""
    from gearte_export import ZIP_DATE

    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(f".{out_path.name}.{os.getpid()}.tmp")
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as z:
            for name in sorted(entries):
                info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
                binary = "binaries/" in name or name.endswith((".so", ".dll", ".dylib"))
                info.external_attr = (0o100755 if binary else 0o100644) << 16
                info.create_system, info.compress_type = 3, zipfile.ZIP_DEFLATED
                z.writestr(info, entries[name], compresslevel=9)
        os.replace(tmp, out_path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _unit_definitions(fmus: list[Path], used: set[str]) -> dict[str, str]:
    """The ``<Unit>`` element (XML text) of each unit in `used`, as the component FMUs define it (the
    first that does), so that GearRig's variables carry their units as the components' do."""
    import xml.etree.ElementTree as ET

    found: dict[str, str] = {}
    for fmu in fmus:
        with zipfile.ZipFile(fmu) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        for unit in root.iter("Unit"):
            name = unit.get("name")
            if name in used and name not in found:
                for e in unit.iter():
                    e.text = e.tail = None
                found[name] = ET.tostring(unit, encoding="unicode", short_empty_elements=True)
    missing = sorted(used - set(found))
    if missing:
        raise ValueError(f"GearRig.fmu: no component FMU defines the unit(s) {', '.join(missing)}")
    return found


def _model_description(guid, channels, speed, load, load_hi, topology, needs_tool: bool,
                       units: Mapping[str, str | None], unit_definitions: Mapping[str, str],
                       states: bool = False, serialize: bool = False) -> str:
    """The modelDescription.xml text; `units` maps each variable's name to its unit (None: none), each
    defined in `unit_definitions` (name -> ``<Unit>`` element). ``states`` / ``serialize``: every
    component declares canGetAndSetFMUstate / canSerializeFMUstate (GearRig's FMU state is theirs and
    its own: host/rig_fmu.c)."""
    from cosim.fmus import project_version

    def unit(name: str) -> str:
        return f" unit={quoteattr(units[name])}" if units.get(name) else ""

    stop = f' stopTime="{topology.stop_time_s!r}"' if topology.stop_time_s is not None else ""
    rows = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName="GearRig" guid="{guid}" '
        f'description="The gear test rig (servo motor, powder brake, spur-gear pair) as one FMU" '
        f'generationTool="gearte {project_version()}" variableNamingConvention="flat" numberOfEventIndicators="0">',
        f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" needsExecutionTool="{str(needs_tool).lower()}" '
        'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" '
        'maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" '
        f'canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="{str(states).lower()}" '
        f'canSerializeFMUstate="{str(states and serialize).lower()}" '
        'providesDirectionalDerivative="false"/>',
        "  <UnitDefinitions>",
        *(f"    {unit_definitions[u]}" for u in sorted(unit_definitions)),
        "  </UnitDefinitions>",
        f'  <DefaultExperiment startTime="{topology.start_time_s!r}"{stop} stepSize="{topology.step_s!r}"/>',
        "  <ModelVariables>",
        f'    <ScalarVariable name="speed_rpm" valueReference="{VR_SPEED}" causality="parameter" variability="fixed" '
        f'initial="exact" description="servo speed set-point at the input shaft, in ({SPEED_RANGE_RPM[0]:g}, '
        f'{SPEED_RANGE_RPM[1]:g}] rpm (a rig at rest is refused)">'
        f'<Real{unit("speed_rpm")} start="{speed!r}" min="{SPEED_RANGE_RPM[0]!r}" max="{SPEED_RANGE_RPM[1]!r}"/>'
        '</ScalarVariable>',
        f'    <ScalarVariable name="load_Nm" valueReference="{VR_LOAD}" causality="parameter" variability="fixed" '
        'initial="exact" description="brake torque on the output shaft, N.m (the residual drag comes on top)">'
        f'<Real{unit("load_Nm")} start="{load!r}" min="0.0" max="{load_hi!r}"/></ScalarVariable>',
    ]
    real_vr, int_vr = 2, 0
    for name, comp, v, kind in channels:
        desc = f"{comp}.{v.name}" + (f": {v.description}" if v.description else "") + (
            f" [{v.unit}]" if getattr(v, "unit", None) else "")
        if kind == "R":
            rows.append(f'    <ScalarVariable name="{name}" valueReference="{real_vr}" causality="output" '
                        f'variability="continuous" description={quoteattr(desc)}><Real{unit(name)}/></ScalarVariable>')
            real_vr += 1
        else:
            rows.append(f'    <ScalarVariable name="{name}" valueReference="{int_vr}" causality="output" '
                        f'variability="discrete" description={quoteattr(desc)}><Integer/></ScalarVariable>')
            int_vr += 1
    rows.append("  </ModelVariables>")
    rows.append("  <ModelStructure>")
    rows.append("    <Outputs>")
    rows += [f'      <Unknown index="{3 + i}"/>' for i in range(len(channels))]
    rows.append("    </Outputs>")
    rows.append("    <InitialUnknowns>")
    rows += [f'      <Unknown index="{3 + i}"/>' for i in range(len(channels))]
    rows.append("    </InitialUnknowns>")
    rows.append("  </ModelStructure>")
    rows.append("</fmiModelDescription>")
    return "\n".join(rows) + "\n"


def build_next_to_ssp(out_dir: os.PathLike | str) -> Path | None:
    """``out_dir/GearRig.fmu`` from ``out_dir/GearRig.ssp`` where the binary exists (linux64), else None."""
    if not binary_path().is_file():
        return None
    return build_rig_fmu(Path(out_dir) / SSP_NAME)
