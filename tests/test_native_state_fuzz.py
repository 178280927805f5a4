"""Crafted serialized FMU states of the native FMUs: every 8-byte slot (each variable's value, each
refused-input value, each internal slot) overwritten with NaN, inf, 1e300 and -1e300. Each crafted state
is refused by fmi2DeSerializeFMUstate / fmi2SetFMUstate with fmi2Error and a message naming the slot,
or it holds only values the instance accepts through its FMI calls anyway (an input the host may set to
any finite number with fmi2SetReal, a parameter without a declared max that exitInitializationMode
accepts), never a crash. The native GearPair accepted NaN in the numeric slots of its Strings and 1e300
as any output (getReal then returned omega_in = 1e300, k_mesh = 1e300)."""

import json
import os
import subprocess
import sys

import pytest

_FUZZ = r"""
import json, math, struct, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
md = read_model_description(fmu); d = extract(fmu)
var = {v.name: v for v in md.modelVariables}
byvr = {v.valueReference: v for v in md.modelVariables}
N = len(md.modelVariables)
def mk(name, params=()):
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate(loggingOn=False); s.setupExperiment(startTime=0.0); s.enterInitializationMode()
    if "fault" in var: s.setString([var["fault"].valueReference], ["broken"])
    for k, x in params: s.setReal([var[k].valueReference], [x])
    s.exitInitializationMode(); return s
a = mk("a")
for i in range(50): a.doStep(i * 1e-4, 1e-4)
ser = a.serializeFMUstate(a.getFMUstate())
off_v = ser.index(b"\n") + 1 + 16                      # header, then magic, phase, two flags (int32)
off_bv = off_v + 8 * N + N                             # values, refused flags, refused values
n_str = sum(1 for v in md.modelVariables if v.type == "String")
off_s = off_bv + 8 * N + 1024 * n_str                  # the Strings' texts, then the internal slots
n_s = (len(ser) - 512 - off_s) // 8                    # the failure's text last (512 bytes)
slots = [(f"value of {byvr[k].name}", off_v + 8 * k, byvr[k]) for k in range(N)]
slots += [(f"refused value of {byvr[k].name}", off_bv + 8 * k, None) for k in range(N)]
slots += [(f"internal slot {k}", off_s + 8 * k, None) for k in range(n_s)]
b = mk("b")
out = {"tried": 0, "refused": 0, "accepted": []}
for name, off, v in slots:
    for x in (math.nan, math.inf, 1e300, -1e300):
        crafted = bytearray(ser); crafted[off:off + 8] = struct.pack("<d", x)
        out["tried"] += 1
        try:
            st = b.deSerializeFMUstate(bytes(crafted))
            b.setFMUstate(st); b.freeFMUstate(st)
        except Exception:
            out["refused"] += 1
            continue
        ok = False          # the same value through the FMI: accepted?
        if v is not None and v.causality == "input":
            try:
                b.setReal([v.valueReference], [x]); ok = True
            except Exception:
                pass
        elif v is not None and v.causality == "parameter" and v.type == "Real":
            try:
                mk("c", [(v.name, x)]).freeInstance(); ok = True
            except Exception:
                pass
        try:
            b.doStep(0.005, 1e-4); stepped = 0
        except Exception:
            stepped = 3
        out["accepted"].append([name, repr(x), ok, stepped])
        b.setFMUstate(b.deSerializeFMUstate(ser))
print("RESULT " + json.dumps(out), flush=True)
"""


@pytest.mark.parametrize("name", ["GearPair", "ServoMotor", "PowderBrake"])
def test_every_crafted_slot_is_refused_or_one_the_fmi_accepts(native_fmu_paths, name):
    r = subprocess.run([sys.executable, "-c", _FUZZ, str(native_fmu_paths[name])], capture_output=True,
                       text=True, timeout=900, env={**os.environ, "GEARTE_FMI_STDERR": "0"})
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout.split("RESULT ", 1)[1])
    assert res["tried"] >= 4 * 20 and res["refused"] >= res["tried"] - 12, res
    bad = [a for a in res["accepted"] if not a[2]]
    assert not bad, f"crafted slots accepted that the FMI refuses: {bad}"
