"""A fixed-step co-simulation master on fmpy's FMU2Slave, driven by an SSD topology.

The master runs any :class:`cosim.ssp.SystemTopology` (the rig's comes from ``GearRig.ssp``) at a
fixed communication step ``h`` (default: the SSD's OSP ``baseStepSize``, 1e-4 s for the rig).

Coupling order (default ``coupling="gauss-seidel"``): within each communication step the
components are stepped one after the other in the order of the SSD's elements (for the rig: motor,
brake, gear), and every input is set just before its component steps, from the newest value its
source has. So for the rig, over the step t_k -> t_k + h:

1. the motor reads the gear's ``omega_in`` at t_k (the previous step's result), steps, gives ``tau``;
2. the brake reads the gear's ``omega_out`` at t_k, steps, gives ``tau``;
3. the gear reads the motor's and brake's new torques and steps (inputs held over the step).

``coupling="jacobi"`` instead feeds every input from the values at t_k (all components step "in
parallel"), which is what libcosim's and ecos's fixed-step algorithms do.

Initialisation: every component is instantiated, given the SSD's bound values (plus overrides),
put in initialisation mode, and the connections are propagated once per component (outputs to
inputs) before ``fmi2ExitInitializationMode``. For the rig this hands the motor's start torque
(``tau_start_Nm``) and the brake's torque to the gear's inputs, from which GearPair computes its
static deflection at ``omega_in_start``: the run starts at speed and in equilibrium.

Recording: every output any connection needs, plus the requested ones, is fetched each step into
one preallocated ``(n_steps + 1, n_columns)`` float64 array; row k holds the outputs at t_k (row 0:
as the FMUs report them after initialisation, e.g. the rig's brake torque is still 0 there because
GearPair reports its speeds only once it has left initialisation mode). The
FMU C functions are called directly through ctypes prototypes taking raw addresses, with the value
references in prebuilt ctypes arrays and the values read and written in place in the record array
(no per-call array building, no copies); the statuses of each component's calls are OR-ed and
checked once (any status above fmi2Warning raises :class:`FMUStepError` with the FMU's log).
The step loop is planned once per topology (:meth:`Master.step_plan`) and run either in C
(`cosim.rig_loop`: ``libgearte_rigloop.so``, one call per chunk of steps, the default) or as
straight-line Python generated from the same plan (one line per C call; ``loop="python"`` or
``GEARTE_RIG_LOOP=python``). Both make the same FMI calls in the same order, so they give the same
arrays on the same FMUs.
"""

from __future__ import annotations

import atexit
import ctypes
import os
import shutil
import tempfile
import threading
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from cosim.ssp import SystemTopology, Value

_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}

# raw prototypes: pointers as plain integers (addresses), so no ctypes objects are built per call.
# PYFUNCTYPE keeps the GIL during the call: the pythonfmu wrapper takes it again right away anyway.
_SET_GET_REAL = ctypes.PYFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                                  ctypes.c_void_p)
_DO_STEP = ctypes.PYFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                             ctypes.c_int)


class FMUStepError(RuntimeError):
    """An FMU returned an error status (the message names the component, call, time and log)."""


# ------------------------------------------------------------------------------- FMU extraction

_lock = threading.Lock()
_unzip_cache: dict[tuple[str, int, int], str] = {}
_unzip_root: str | None = None
_md_cache: dict[tuple[str, int, int], object] = {}


def _cleanup() -> None:
    if _unzip_root is not None:
        shutil.rmtree(_unzip_root, ignore_errors=True)


def _key(path: Path) -> tuple[str, int, int]:
    st = path.stat()
    return (str(path.resolve()), st.st_mtime_ns, st.st_size)


def unpacked_fmu(fmu_path: os.PathLike | str) -> tuple[str, object]:
    """(unzip directory, model description) of an FMU, extracted once per process."""
    global _unzip_root
    from fmpy import extract, read_model_description

    path = Path(fmu_path)
    if not path.exists():
        raise FileNotFoundError(f"FMU not found: {path}")
    if path.is_dir():
        return str(path), read_model_description(str(path / "modelDescription.xml"))
    key = _key(path)
    with _lock:
        folder = _unzip_cache.get(key)
        if folder is None or not os.path.isdir(folder):
            if _unzip_root is None:
                _unzip_root = tempfile.mkdtemp(prefix="gearte-fmu-")
                atexit.register(_cleanup)
            folder = extract(str(path), unzipdir=tempfile.mkdtemp(prefix=path.stem + "-", dir=_unzip_root))
            _unzip_cache[key] = folder
            _md_cache[key] = read_model_description(str(path))
        return folder, _md_cache[key]


# ------------------------------------------------------------------------------- one FMU instance


class _Instance:
    """One instantiated co-simulation FMU, with a logger that keeps the last messages."""

    def __init__(self, name: str, fmu_path: os.PathLike | str, logging_on: bool = True) -> None:
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy import calloc, free

        self.name = name
        self.messages: list[str] = []
        unzip, md = unpacked_fmu(fmu_path)
        if md.coSimulation is None:
            raise ValueError(f"{fmu_path} is not a co-simulation FMU")
        if md.fmiVersion != "2.0":
            raise ValueError(f"{fmu_path}: FMI version must be 2.0, got {md.fmiVersion}")
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}

        def logger(env, instance_name, status, category, message):  # noqa: ARG001
            text = message.decode("utf-8", "replace") if message else ""
            if len(self.messages) >= 200:
                del self.messages[:100]
            self.messages.append(f"[{_STATUS.get(status, status)}] {text}")

        self._logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self._alive = False
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        self._alive = True
        self.component = self.fmu.component  # c_void_p
        dll = self.fmu.dll
        #: the FMU binary's entry points of the step loop, as addresses (the C loop calls them)
        self.addresses = {fn: ctypes.cast(getattr(dll, fn), ctypes.c_void_p).value
                          for fn in ("fmi2SetReal", "fmi2GetReal", "fmi2GetInteger", "fmi2DoStep")}
        self.set_real = _SET_GET_REAL(self.addresses["fmi2SetReal"])
        self.get_real = _SET_GET_REAL(self.addresses["fmi2GetReal"])
        self.get_integer = _SET_GET_REAL(self.addresses["fmi2GetInteger"])  # same prototype (void* values)
        self.do_step = _DO_STEP(self.addresses["fmi2DoStep"])

    def var(self, name: str):
        try:
            return self.vars[name]
        except KeyError:
            raise ValueError(f"{self.name} ({self.md.modelName}) has no variable named {name!r}") from None

    def set_value(self, name: str, value: Value) -> None:
        v = self.var(name)
        vr = [v.valueReference]
        try:
            if v.type == "Real":
                self.fmu.setReal(vr, [float(value)])
            elif v.type in ("Integer", "Enumeration"):
                self.fmu.setInteger(vr, [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            elif v.type == "String":
                self.fmu.setString(vr, [str(value)])
            else:
                raise ValueError(f"{self.name}.{name}: unsupported type {v.type}")
        except Exception as exc:  # fmpy raises FMICallException on an error status
            raise FMUStepError(f"{self.name}: setting {name} = {value!r} failed ({exc}){self.log_tail()}") from exc

    def log_tail(self, n: int = 12) -> str:
        if not self.messages:
            return ""
        return "\nFMU log:\n  " + "\n  ".join(self.messages[-n:])

    def close(self) -> None:
        if self._alive:
            self._alive = False
            try:
                self.fmu.terminate()
            except Exception:  # noqa: BLE001 - an FMU that already failed may refuse to terminate
                pass
            try:
                self.fmu.freeInstance()
            except Exception:  # noqa: BLE001
                pass


# ------------------------------------------------------------------------------- the master


class Master:
    """Fixed-step master for one topology.

    Parameters
    ----------
    topology : SystemTopology
        Components, connections and bound values (usually from :func:`cosim.ssp.read_ssp`).
    fmu_paths : mapping
        Component name -> FMU file (or unpacked folder).
    record : sequence of str, optional
        Outputs to record, as ``"component.variable"``; an input name records the output that
        feeds it. Default: every output of every component.
    parameters : mapping, optional
        Values overriding or adding to the SSD's bindings (``"component.variable"`` keys).
    step_s : float, optional
        Communication step in s. Default: the topology's (the SSD's OSP baseStepSize).
    order : sequence of str, optional
        Component stepping order. Default: the SSD's element order.
    coupling : {"gauss-seidel", "jacobi"}
        See the module docstring. Default "gauss-seidel".
    logging_on : bool
        Instantiate the FMUs with logging on (default), so their error messages reach
        :class:`FMUStepError`.
    loop : {"c", "python"}, optional
        The step loop: the C loop (`cosim.rig_loop`, default where it loads) or the generated Python
        one; default ``$GEARTE_RIG_LOOP``, else "c". Both give the same record arrays.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, topology: SystemTopology, fmu_paths: Mapping[str, os.PathLike | str],
                 record: Sequence[str] | None = None, parameters: Mapping[str, Value] | None = None,
                 step_s: float | None = None, order: Sequence[str] | None = None,
                 coupling: str = "gauss-seidel", logging_on: bool = True, loop: str | None = None) -> None:
        from cosim.rig_loop import resolve_loop

        if coupling not in ("gauss-seidel", "jacobi"):
            raise ValueError(f"coupling must be 'gauss-seidel' or 'jacobi', got {coupling!r}")
        self.topology = topology.with_parameters(parameters) if parameters else topology
        self.step_s = float(step_s if step_s is not None else self.topology.step_s)
        if not (self.step_s > 0.0):
            raise ValueError(f"step_s must be > 0, got {self.step_s}")
        self.coupling = coupling
        #: the step loop that runs: "c" or "python" (`cosim.rig_loop.resolve_loop`)
        self.loop = resolve_loop(loop)
        names = [c.name for c in self.topology.components]
        self.order = list(order) if order is not None else names
        if sorted(self.order) != sorted(names):
            raise ValueError(f"order must list each of {names} once, got {list(order or [])}")
        self._instances: dict[str, _Instance] = {}
        self._rec: np.ndarray | None = None
        self.time_s = self.topology.start_time_s
        try:
            for name in self.order:
                if name not in fmu_paths:
                    raise ValueError(f"no FMU given for component {name!r}")
                self._instances[name] = _Instance(name, fmu_paths[name], logging_on=logging_on)
            self._plan(record)
        except BaseException:
            self.close()
            raise

    # -- layout ----------------------------------------------------------------------------
    def _plan(self, record: Sequence[str] | None) -> None:
        inst = self._instances
        sources: dict[tuple[str, str], tuple[str, str]] = {}  # (end comp, input) -> (start, output)
        for c in self.topology.connections:
            for comp, var, want in ((c.start_element, c.start_connector, "output"),
                                    (c.end_element, c.end_connector, "input")):
                v = inst[comp].var(var)
                if v.causality != want or v.type != "Real":
                    raise ValueError(f"connection {c.start_element}.{c.start_connector} -> "
                                     f"{c.end_element}.{c.end_connector}: {comp}.{var} must be a "
                                     f"Real {want}, it is a {v.type} {v.causality}")
            key = (c.end_element, c.end_connector)
            if key in sources:
                raise ValueError(f"input {key[0]}.{key[1]} is connected twice")
            sources[key] = (c.start_element, c.start_connector)
        self._sources = sources

        if record is None:
            record = [f"{n}.{v.name}" for n in self.order for v in inst[n].md.modelVariables
                      if v.causality == "output" and v.type == "Real"]
        wanted: dict[str, list[str]] = {n: [] for n in self.order}
        wanted_int: dict[str, list[str]] = {n: [] for n in self.order}   # Integer outputs (own array)
        self._record_keys: list[tuple[str, tuple[str, str]]] = []
        for key in record:
            comp, _, var = key.partition(".")
            if comp not in inst:
                raise ValueError(f"record: no component named {comp!r} (have {self.order})")
            v = inst[comp].var(var)
            if v.causality == "input":
                if (comp, var) not in sources:
                    raise ValueError(f"record: {key} is an unconnected input")
                comp, var = sources[(comp, var)]
            elif v.causality != "output" or v.type not in ("Real", "Integer"):
                raise ValueError(f"record: {key} must be a Real or Integer output (or connected input)")
            self._record_keys.append((key, (comp, var)))
            block = wanted_int[comp] if v.type == "Integer" else wanted[comp]
            if var not in block:
                block.append(var)
        # connected outputs first in each block, blocks in stepping order: inputs fed from
        # neighbouring blocks (the gear's tau_in, tau_load) then lie side by side in memory
        blocks: dict[str, list[str]] = {}
        for n in self.order:
            conn_out = [c.start_connector for c in self.topology.connections if c.start_element == n]
            block = list(dict.fromkeys(conn_out + wanted[n]))
            blocks[n] = block
        col = 0
        self._col: dict[tuple[str, str], int] = {}
        self._block_start: dict[str, int] = {}
        for n in self.order:
            self._block_start[n] = col
            for var in blocks[n]:
                self._col[(n, var)] = col
                col += 1
        self._blocks = blocks
        self.n_columns = col
        icol = 0
        self._icol: dict[tuple[str, str], int] = {}
        self._iblock_start: dict[str, int] = {}
        for n in self.order:
            self._iblock_start[n] = icol
            for var in wanted_int[n]:
                self._icol[(n, var)] = icol
                icol += 1
        self._iblocks = wanted_int
        self.n_icolumns = icol

    # -- initialisation --------------------------------------------------------------------
    def initialise(self) -> None:
        """Set bound values, propagate connections, exit initialisation mode (t = start time)."""
        t0 = self.topology.start_time_s
        inst = self._instances
        for n in self.order:
            i = inst[n]
            i.fmu.setupExperiment(startTime=t0)
            for var, value in self.topology.component(n).parameters.items():
                i.set_value(var, value)
        for n in self.order:
            self._checked(n, "fmi2EnterInitializationMode", inst[n].fmu.enterInitializationMode)
        for _ in range(len(self.order)):
            for n in self.order:
                for (end, var), (src, out) in self._sources.items():
                    if end == n:
                        value = inst[src].fmu.getReal([inst[src].var(out).valueReference])[0]
                        inst[n].fmu.setReal([inst[n].var(var).valueReference], [value])
        for n in self.order:
            self._checked(n, "fmi2ExitInitializationMode", inst[n].fmu.exitInitializationMode)
        self.time_s = t0

    def _checked(self, n: str, what: str, fn) -> None:
        try:
            fn()
        except Exception as exc:
            raise FMUStepError(f"{n}: {what} failed ({exc}){self._instances[n].log_tail()}") from exc

    # -- the step loop ---------------------------------------------------------------------
    def step_plan(self):
        """The plan of one communication step (:class:`cosim.rig_loop.StepPlan`): per component in
        stepping order, its inputs grouped into runs of consecutive record columns (from row k, or
        row k + 1 for a source stepped earlier in the step under Gauss-Seidel), its Real output block
        and its Integer output block. Both loops (Python and C) execute this one plan."""
        from cosim.rig_loop import ComponentPlan, StepPlan

        inst = self._instances
        stepped: set[str] = set()
        comps = []
        for n in self.order:
            i = inst[n]
            ins = []
            for (end, var), (src, out) in self._sources.items():
                if end != n:
                    continue
                row = 1 if (self.coupling == "gauss-seidel" and src in stepped) else 0
                ins.append((row, self._col[(src, out)], i.var(var).valueReference))
            ins.sort()
            runs: list[list[tuple[int, int, int]]] = []
            for item in ins:
                if runs and runs[-1][-1][0] == item[0] and runs[-1][-1][1] + 1 == item[1]:
                    runs[-1].append(item)
                else:
                    runs.append([item])
            comps.append(ComponentPlan(
                name=n, runs=tuple((run[0][0], run[0][1], tuple(r[2] for r in run)) for run in runs),
                out_col=self._block_start[n], out_vrs=tuple(i.var(v).valueReference for v in self._blocks[n]),
                iout_col=self._iblock_start[n],
                iout_vrs=tuple(i.var(v).valueReference for v in self._iblocks[n])))
            stepped.add(n)
        return StepPlan(tuple(comps))

    def _compile(self, rec: np.ndarray, irec: np.ndarray):
        """Generate the straight-line Python step loop of :meth:`step_plan` for these record arrays."""
        inst = self._instances
        env: dict[str, object] = {}
        lines = ["def loop(k0, k1, t0, h):",
                 "    k = k0",
                 "    for k in range(k0, k1):",
                 "        t = t0 + k * h",
                 f"        r0 = base + k * {rec.strides[0]}",
                 f"        r1 = r0 + {rec.strides[0]}",
                 f"        i1 = ibase + (k + 1) * {irec.strides[0]}"]
        env["base"] = rec.ctypes.data
        env["ibase"] = irec.ctypes.data
        self._keep = []
        for ci, p in enumerate(self.step_plan().components):
            i = inst[p.name]
            env[f"c{ci}"] = getattr(i.component, "value", i.component)
            env[f"set{ci}"], env[f"get{ci}"], env[f"step{ci}"] = i.set_real, i.get_real, i.do_step
            env[f"geti{ci}"] = i.get_integer
            calls = []
            for ri, (row, col, vrs) in enumerate(p.runs):
                vr = (ctypes.c_uint * len(vrs))(*vrs)
                self._keep.append(vr)
                env[f"vi{ci}_{ri}"] = ctypes.addressof(vr)
                calls.append(f"set{ci}(c{ci}, vi{ci}_{ri}, {len(vrs)}, {('r0', 'r1')[row]} + {8 * col})")
            calls.append(f"step{ci}(c{ci}, t, h, 1)")
            if p.out_vrs:
                vr = (ctypes.c_uint * len(p.out_vrs))(*p.out_vrs)
                self._keep.append(vr)
                env[f"vo{ci}"] = ctypes.addressof(vr)
                calls.append(f"get{ci}(c{ci}, vo{ci}, {len(p.out_vrs)}, r1 + {8 * p.out_col})")
            if p.iout_vrs:
                vr = (ctypes.c_uint * len(p.iout_vrs))(*p.iout_vrs)
                self._keep.append(vr)
                env[f"voi{ci}"] = ctypes.addressof(vr)
                calls.append(f"geti{ci}(c{ci}, voi{ci}, {len(p.iout_vrs)}, i1 + {4 * p.iout_col})")
            lines.append("        s = " + " | ".join(calls))
            lines.append(f"        if s > 1: return k, {ci}, s")
        lines.append("    return k1, -1, 0")
        src = "\n".join(lines)
        exec(compile(src, f"<gearte master loop {self.topology.name}>", "exec"), env)  # noqa: S102
        self.loop_source = src
        return env["loop"]

    def _c_loop(self, rec: np.ndarray, irec: np.ndarray):
        """The C loop (:class:`cosim.rig_loop.CLoop`) of :meth:`step_plan` over these record arrays."""
        from cosim.rig_loop import CLoop

        functions = []
        for n in self.order:
            i = self._instances[n]
            functions.append((getattr(i.component, "value", i.component), i.addresses["fmi2SetReal"],
                              i.addresses["fmi2GetReal"], i.addresses["fmi2GetInteger"],
                              i.addresses["fmi2DoStep"]))
        return CLoop(self.step_plan(), functions, rec, irec).run

    def run(self, n_steps: int) -> np.ndarray:
        """Advance ``n_steps`` communication steps; return the record array (n_steps + 1 rows)."""
        if n_steps < 0:
            raise ValueError(f"n_steps must be >= 0, got {n_steps}")
        inst = self._instances
        rec = np.zeros((n_steps + 1, max(self.n_columns, 1)), dtype=np.float64)
        # row 0: the outputs at the start
        for n in self.order:
            block = self._blocks[n]
            if block:
                vals = inst[n].fmu.getReal([inst[n].var(v).valueReference for v in block])
                s = self._block_start[n]
                rec[0, s:s + len(block)] = vals
        irec = np.zeros((n_steps + 1, max(self.n_icolumns, 1)), dtype=np.int32)   # fmi2Integer = int
        for n in self.order:
            iblock = self._iblocks[n]
            if iblock:
                s = self._iblock_start[n]
                irec[0, s:s + len(iblock)] = inst[n].fmu.getInteger(
                    [inst[n].var(v).valueReference for v in iblock])
        self._irec = irec
        loop = self._c_loop(rec, irec) if self.loop == "c" else self._compile(rec, irec)
        h = self.step_s
        t0 = self.time_s
        k, ci, status = loop(0, n_steps, t0, h)
        self._rec = rec
        if ci >= 0:
            n = self.order[ci]
            t = t0 + k * h
            raise FMUStepError(
                f"{n} ({inst[n].md.modelName}) returned fmi2{_STATUS.get(status, status)} in the "
                f"step from t = {t:.6g} s (step {k}, h = {h:g} s){inst[n].log_tail()}")
        self.time_s = t0 + n_steps * h
        return rec

    def column(self, key: str) -> int:
        """Column of a recorded ``"component.variable"`` in the array :meth:`run` returns."""
        for k, src in self._record_keys:
            if k == key and src in self._col:
                return self._col[src]
        raise KeyError(f"{key!r} is not recorded (as a Real column)")

    def recorded(self, rec: np.ndarray, first_row: int = 0, n_rows: int | None = None) -> dict[str, np.ndarray]:
        """Recorded channels from rows ``first_row`` .. ``first_row + n_rows`` (copies)."""
        end = rec.shape[0] if n_rows is None else first_row + n_rows
        out = {}
        for k, src in self._record_keys:
            if src in self._col:
                out[k] = np.ascontiguousarray(rec[first_row:end, self._col[src]])
            else:   # an Integer output, from the Integer array of the same run
                out[k] = np.ascontiguousarray(self._irec[first_row:end, self._icol[src]])
        return out

    def close(self) -> None:
        for i in list(self._instances.values())[::-1]:
            i.close()
        self._instances = {}

    def __enter__(self) -> "Master":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # pragma: no cover - safety net
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass


def simulate(topology: SystemTopology, fmu_paths: Mapping[str, os.PathLike | str], duration_s: float,
             settle_s: float = 0.0, record: Sequence[str] | None = None,
             parameters: Mapping[str, Value] | None = None, step_s: float | None = None,
             order: Sequence[str] | None = None, coupling: str = "gauss-seidel",
             loop: str | None = None) -> dict[str, np.ndarray]:
    """Run a topology and return the recorded channels after the settle time.

    The record holds ``round(duration_s / h)`` samples at t = settle_s + j h (j = 0, 1, ...), keyed
    ``"component.variable"``, plus ``"time_s"`` = j h (time since the end of the settle period).
    """
    if not (duration_s > 0.0):
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    if not (settle_s >= 0.0):
        raise ValueError(f"settle_s must be >= 0, got {settle_s}")
    with Master(topology, fmu_paths, record=record, parameters=parameters, step_s=step_s,
                order=order, coupling=coupling, loop=loop) as m:
        h = m.step_s
        n_settle = int(round(settle_s / h))
        n_rec = int(round(duration_s / h))
        m.initialise()
        rec = m.run(n_settle + n_rec - 1)
        out = m.recorded(rec, n_settle, n_rec)
    out["time_s"] = np.arange(n_rec) * h
    return out
