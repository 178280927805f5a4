"""A raw FMI 2.0 host for the hostile tests: instantiate an FMU with a logger that records every
message (status, category, text), so a test can assert what each refused call returned and logged.

Run as a child process (a crash must fail the test, not take pytest down):
``python tests/fmi_raw_host.py FMU SCRIPT`` executes ``SCRIPT`` (Python source) with ``fn`` (the FMI
functions), ``c`` (the instance, after exitInitializationMode unless ``RAW_HOST_PHASE=instantiated``),
``vr`` ({name: value reference}), ``log`` (the list of [status, category, message] so far) and
``md`` (fmpy's model description) in scope; it prints what the script puts in ``out`` as one JSON line.
"""

import ctypes
import json
import os
import sys


def open_fmu(fmu_path: str, phase: str = "stepping"):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
    from fmpy.logging import addLoggerProxy

    md = read_model_description(fmu_path)
    log = []

    def logger(env, name, status, category, message):
        log.append([int(status), (category or b"").decode(errors="replace"),
                    (message or b"").decode(errors="replace")])

    libc = ctypes.CDLL(None)
    libc.calloc.restype, libc.calloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t, ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
    addLoggerProxy(ctypes.byref(cb))
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu_path),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="raw")
    f.instantiate(callbacks=cb, loggingOn=True)
    f._keep = (cb, logger)
    if phase != "instantiated":
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
    return f, md, log


if __name__ == "__main__":
    f, md, log = open_fmu(sys.argv[1], os.environ.get("RAW_HOST_PHASE", "stepping"))
    scope = {"fn": f._functions, "c": f.component, "f": f, "md": md, "log": log, "ctypes": ctypes,
             "vr": {v.name: v.valueReference for v in md.modelVariables}, "out": {}}
    exec(sys.argv[2], scope)
    print("RESULT " + json.dumps(scope["out"]), flush=True)
