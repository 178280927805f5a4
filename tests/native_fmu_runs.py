"""Run an FMU under fmpy's FMU2Slave with parameters and scheduled inputs (shared by the native tests).

:func:`run` returns the outputs read after exitInitializationMode and after every step, as an array
(steps + 1, outputs); :func:`first_difference` locates where two such runs part.
"""

from __future__ import annotations

import math
import shutil
import tempfile

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks


class Logged:
    """fmpy callbacks that keep the FMU's log messages (``messages``: (status, text))."""

    def __init__(self):
        self.messages = []
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self.callbacks.freeMemory = defaultCallbacks.freeMemory

    def _log(self, env, name, status, category, message):
        self.messages.append((int(status), message.decode(errors="replace")))

    def text(self) -> str:
        return "\n".join(m for _s, m in self.messages)


class Instance:
    """One instance of an FMU (extracted to a temp folder; ``close()`` frees and deletes it)."""

    def __init__(self, fmu, name="instance"):
        self.md = read_model_description(str(fmu))
        self.dir = extract(str(fmu), tempfile.mkdtemp(prefix="gearte_native_test_"))
        self.log = Logged()
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate(callbacks=self.log.callbacks, loggingOn=False)
        self.vars = {v.name: v for v in self.md.modelVariables}
        # the Real outputs, then the Integer ones (GearPair's contact), read as such
        self.real_outputs = [v.name for v in self.md.modelVariables if v.causality == "output" and v.type == "Real"]
        self.int_outputs = [v.name for v in self.md.modelVariables if v.causality == "output" and v.type != "Real"]
        self.outputs = self.real_outputs + self.int_outputs

    def set(self, name, value):
        v = self.vars[name]
        vr = [v.valueReference]
        if v.type == "Real":
            self.slave.setReal(vr, [float(value)])
        elif v.type == "Boolean":
            self.slave.setBoolean(vr, [bool(value)])
        else:
            self.slave.setInteger(vr, [int(value)])

    def get_outputs(self) -> list:
        values = self.slave.getReal([self.vars[n].valueReference for n in self.real_outputs])
        if self.int_outputs:
            values = list(values) + [float(x) for x in
                                     self.slave.getInteger([self.vars[n].valueReference for n in self.int_outputs])]
        return values

    def set_string(self, name, value):
        self.slave.setString([self.vars[name].valueReference], [value])

    def close(self):
        try:
            self.slave.freeInstance()
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)


def run(fmu, parameters: dict, inputs: dict, stop_s: float = 1.0, h_s: float = 1e-4, h_later_s=None):
    """Outputs of ``fmu`` over ``stop_s`` at steps of ``h_s`` (from half-way on ``h_later_s`` if given).

    ``inputs``: {name: function of time t (s)} set before each step at its start (and before
    initialisation at t = 0). Returns (outputs array (n + 2, k): row 0 read in initialization mode,
    row 1 after exitInitializationMode, then one row per step; output names).
    """
    inst = Instance(fmu)
    try:
        s = inst.slave
        s.setupExperiment(startTime=0.0)
        for name, value in parameters.items():
            if isinstance(value, str):
                inst.set_string(name, value)
            else:
                inst.set(name, value)
        for name, f in inputs.items():
            inst.set(name, f(0.0))
        s.enterInitializationMode()
        rows = [inst.get_outputs()]
        s.exitInitializationMode()
        rows.append(inst.get_outputs())
        t, n = 0.0, int(round(stop_s / h_s))
        for k in range(n):
            h = h_s if (h_later_s is None or k < n // 2) else h_later_s
            for name, f in inputs.items():
                inst.set(name, f(t))
            s.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            rows.append(inst.get_outputs())
            t += h
        return np.array(rows), inst.outputs
    finally:
        inst.close()


def first_difference(a: np.ndarray, b: np.ndarray, names, rel_rms: float):
    """None if every column of ``a`` and ``b`` agrees within ``rel_rms`` x that column's RMS (of ``a``),
    else a sentence naming the first differing row (step) and variable."""
    if a.shape != b.shape:
        return f"the runs have different shapes {a.shape} and {b.shape}"
    rms = np.sqrt(np.mean(a ** 2, axis=0))
    bound = rel_rms * np.where(rms > 0, rms, 1.0)
    bad = ~(np.abs(a - b) <= bound)
    if not bad.any():
        return None
    row, col = np.argwhere(bad)[0]
    step = {0: "in initialization mode", 1: "after exitInitializationMode"}.get(row, f"after step {row - 1}")
    return (f"{names[col]} differs first {step}: {a[row, col]!r} against {b[row, col]!r} (|diff| "
            f"{abs(a[row, col] - b[row, col]):.3g} > {rel_rms:g} x rms {rms[col]:.6g}); "
            f"{int(bad.sum())} values differ in all")


def sine(offset, amplitude, frequency_Hz):
    """t -> offset + amplitude sin(2 pi f t)."""
    return lambda t: offset + amplitude * math.sin(2.0 * math.pi * frequency_Hz * t)
