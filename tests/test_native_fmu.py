"""The native ServoMotor and PowderBrake FMUs (gearte_native) against the pythonfmu ones.

The pythonfmu slaves are the definition of the models. The native C ports use the same floating-point
operations in the same order (-ffp-contract=off), and the same random draws (tests/test_native_rng.py:
bit-identical), so the two builds differ only where libm's exp, sin, tanh, fmod, hypot or atan2 differ
from the ones Python/numpy called (a few ulp, then damped: both models are stable first-order lags).
Over 1 s at 1e-4 s the outputs agree to about 1e-15 of their RMS; the bound asserted is 1e-9 of each
output's RMS (the project's cross-build tolerance), and a failure names the first differing step and
variable.
"""

import math
import struct
import threading

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

import gearte_build
import gearte_native
from gearte_native import codegen, package

from native_fmu_runs import Instance, first_difference, run, sine

REL_RMS = 1e-9


@pytest.fixture(scope="module")
def pythonfmu_fmus(tmp_path_factory):
    return gearte_build.build_all(tmp_path_factory.mktemp("pythonfmu"), only=list(gearte_native.MODELS))


@pytest.fixture(scope="module")
def native_fmus(tmp_path_factory):
    return package.build_native_fmus(tmp_path_factory.mktemp("native"))


@pytest.mark.parametrize("name", gearte_native.MODELS)
def test_variables_are_the_pythonfmu_ones(name, pythonfmu_fmus, native_fmus):
    """Names, value references, types, causality, variability, initial, units, ranges, starts and
    descriptions: the native model description is generated from the slave's table."""
    py = read_model_description(str(pythonfmu_fmus[name]))
    nat = read_model_description(str(native_fmus[name]))
    keys = ("name", "valueReference", "type", "causality", "variability", "initial", "unit", "displayUnit",
            "min", "max", "start", "nominal", "description", "declaredType")

    def table(md):
        return [tuple(str(getattr(v, k, None)) for k in keys) for v in md.modelVariables]

    assert table(nat) == table(py)
    assert [u.name for u in nat.unitDefinitions] == [u.name for u in py.unitDefinitions]
    assert nat.guid != py.guid and nat.guid == gearte_native.model_guid(name)
    assert nat.coSimulation.needsExecutionTool is False


@pytest.mark.parametrize("name", gearte_native.MODELS)
def test_compiled_variable_table_is_generated_from_the_slave(name):
    """The committed <Model>/variables.h (compiled into the binaries) is what the slave's table gives."""
    assert (gearte_native.HERE / name / "variables.h").read_text() == codegen.variables_header(name)


@pytest.mark.parametrize("name", gearte_native.MODELS)
def test_fmpy_validation_is_clean(name, native_fmus):
    assert validate_fmu(str(native_fmus[name])) == []


SERVO_CASES = {
    "defaults with ripple": ({"tau_start_Nm": 1.0}, {"omega": sine(62.8, 0.4, 13.0)}),
    "wander on, other motor": ({"tau_start_Nm": 0.5, "wander_rms_rad_s": 0.5, "wander_seed": 7, "pole_pairs": 3,
                                "slots": 9, "ripple_phase_rad": 0.3, "speed_rpm": 450.0},
                               {"omega": sine(47.0, 0.3, 9.0)}),
    "saturating, setpoint input": ({"use_omega_ref": True, "tau_max_Nm": 2.0, "kp_Nm_s_per_rad": 1.0,
                                    "ti_s": 0.005, "tc_s": 2e-4},
                                   {"omega": sine(30.0, 25.0, 2.0), "omega_ref": sine(40.0, 5.0, 1.5)}),
    "ideal drive, wander, seed 2^31-1": ({"cogging_Nm": 0.0, "ripple_e1_Nm": 0.0, "ripple_e2_Nm": 0.0,
                                          "ripple_e6_Nm": 0.0, "wander_rms_rad_s": 1.5, "wander_bandwidth_Hz": 80.0,
                                          "wander_seed": 2 ** 31 - 1}, {"omega": sine(62.8, 0.0, 1.0)}),
}
BRAKE_CASES = {
    "10 N.m with ripple": ({"torque_Nm": 10.0}, {"omega": sine(20.9, 0.2, 11.0)}),
    "fluctuation and drag": ({"torque_Nm": 4.0, "fluctuation_rms_frac": 0.05, "fluctuation_seed": 11,
                              "residual_torque_Nm": 0.3, "ripple_phase_rad": 0.5},
                             {"omega": sine(20.9, 0.5, 3.0)}),
    "setpoint input clamped, reversing": ({"use_torque_ref": True, "time_constant_s": 0.01, "omega_smooth_rad_s": 2.0},
                                          {"torque_ref": sine(25.0, 40.0, 2.0), "omega": sine(0.0, 5.0, 1.3)}),
    "fluctuation only": ({"torque_Nm": 30.0, "ripple_1x_frac": 0.0, "ripple_2x_frac": 0.0,
                          "fluctuation_rms_frac": 0.2, "fluctuation_bandwidth_Hz": 40.0, "fluctuation_seed": 0},
                         {"omega": sine(20.9, 0.0, 1.0)}),
}
CASES = [("ServoMotor", k, *v) for k, v in SERVO_CASES.items()] + [("PowderBrake", k, *v) for k, v in BRAKE_CASES.items()]


@pytest.mark.parametrize("name, case, parameters, inputs", CASES, ids=[f"{c[0]}: {c[1]}" for c in CASES])
def test_outputs_equal_the_pythonfmu_build(name, case, parameters, inputs, pythonfmu_fmus, native_fmus):
    """1 s at 1e-4 s (the second half at 2.5e-4 s: a change of step size restarts the wander's time base)."""
    py, names = run(pythonfmu_fmus[name], parameters, inputs, h_later_s=2.5e-4)
    nat, _ = run(native_fmus[name], parameters, inputs, h_later_s=2.5e-4)
    assert np.all(np.isfinite(py)) and np.std(py[:, 0]) > 0   # the case moves
    problem = first_difference(py, nat, names, REL_RMS)
    assert problem is None, f"{name} ({case}): {problem}"


def _refusal(fmu, parameters):
    inst = Instance(fmu)
    try:
        inst.slave.setupExperiment(startTime=0.0)
        for k, v in parameters.items():
            inst.set(k, v)
        inst.slave.enterInitializationMode()
        with pytest.raises(FMICallException):
            inst.slave.exitInitializationMode()
        with pytest.raises(FMICallException):
            inst.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-4)
        return inst.log.text()
    finally:
        inst.close()


@pytest.mark.parametrize("name, parameters, expected", [
    ("ServoMotor", {"speed_rpm": 7000.0}, "parameter speed_rpm must be in [0, 6000] rpm, got 7000.0"),
    ("ServoMotor", {"ti_s": math.nan}, "parameter ti_s must be a finite number, got nan"),
    ("ServoMotor", {"pole_pairs": 0}, "parameter pole_pairs must be in [1, 1000], got 0"),
    ("ServoMotor", {"tau_start_Nm": 5.0, "tau_max_Nm": 3.0}, "parameter tau_start_Nm must be within ±tau_max_Nm = ±3 N.m"),
    ("ServoMotor", {"cogging_Nm": 20.0}, "parameter cogging_Nm must be in [0, tau_max_Nm = 12] N.m, got 20.0"),
    ("PowderBrake", {"torque_Nm": 60.0}, "parameter torque_Nm must be in [0, 50] N.m, got 60.0"),
    ("PowderBrake", {"fluctuation_rms_frac": 0.3}, "parameter fluctuation_rms_frac must be in [0, 0.2], got 0.3"),
])
def test_a_bad_parameter_is_refused_with_its_name_and_range(name, parameters, expected, native_fmus):
    assert expected in _refusal(native_fmus[name], parameters)


def test_calls_out_of_sequence_and_bad_references_are_refused(native_fmus):
    inst = Instance(native_fmus["ServoMotor"])
    try:
        s = inst.slave
        with pytest.raises(FMICallException):
            s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-4)
        assert "exitInitializationMode has not been called" in inst.log.text()
        with pytest.raises(FMICallException):
            s.getReal([99])
        assert "value reference 99 is not a Real variable (no variable of ServoMotor has it (valid: 0..19))" \
            in inst.log.text()
        with pytest.raises(FMICallException):
            s.setReal([inst.vars["tau"].valueReference], [1.0])
        assert "'tau' is a Real output" in inst.log.text()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        with pytest.raises(FMICallException):
            s.setReal([inst.vars["speed_rpm"].valueReference], [100.0])
        assert "parameter speed_rpm is fixed" in inst.log.text()
        with pytest.raises(FMICallException):
            s.setReal([inst.vars["omega"].valueReference], [math.inf])
        with pytest.raises(FMICallException):
            s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-4)
        assert "non-finite input (omega=inf)" in inst.log.text()
        s.setReal([inst.vars["omega"].valueReference], [60.0])
        for bad_h in (0.0, -1e-4, math.nan, 11.0):
            with pytest.raises(FMICallException):
                s.doStep(currentCommunicationPoint=0.0, communicationStepSize=bad_h)
        assert "communicationStepSize must be in (0, 10] s, got nan (state kept)" in inst.log.text()
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-4)
    finally:
        inst.close()


def _stepped(inst, n, t0=0.0, h=1e-4):
    out = []
    for k in range(n):
        inst.slave.doStep(currentCommunicationPoint=t0 + k * h, communicationStepSize=h)
        out.append(inst.get_outputs()[0])
    return out


@pytest.mark.parametrize("name, parameters", [
    ("ServoMotor", {"wander_rms_rad_s": 0.5, "tau_start_Nm": 1.0}),
    ("PowderBrake", {"torque_Nm": 10.0, "fluctuation_rms_frac": 0.05})])
def test_fmu_state_round_trips_into_another_instance(name, parameters, native_fmus):
    """A state saved mid-run, serialized and restored into a fresh instance, continues bit for bit."""
    a, b = Instance(native_fmus[name], "a"), Instance(native_fmus[name], "b")
    try:
        for inst in (a, b):
            inst.slave.setupExperiment(startTime=0.0)
            for k, v in parameters.items():
                inst.set(k, v)
            inst.set("omega", 50.0)
            inst.slave.enterInitializationMode()
            inst.slave.exitInitializationMode()
        _stepped(a, 777)
        state = a.slave.getFMUstate()
        data = a.slave.serializeFMUstate(state)
        a.slave.freeFMUstate(state)
        expected = _stepped(a, 500, t0=777e-4)
        restored = b.slave.deSerializeFMUstate(data)
        b.slave.setFMUstate(restored)
        b.slave.freeFMUstate(restored)
        assert _stepped(b, 500, t0=777e-4) == expected
    finally:
        a.close()
        b.close()


def _crafted(data: bytes, slot: int, value: float, n_variables: int) -> bytes:
    """``data`` with internal-state slot ``slot`` set to ``value`` (the serialized layout of fmu.c)."""
    header = data.index(b"\n") + 1
    offset = header + 16 + 8 * n_variables + n_variables + 8 * n_variables + 8 * slot
    return data[:offset] + struct.pack("<d", value) + data[offset + 8:]


@pytest.mark.parametrize("name, slot, value, expected", [
    ("ServoMotor", 1, 1e18, "the state's tau_Nm must be in [-12.000000012"),
    ("ServoMotor", 0, 1e300, "the state's integrator_Nm must be in [-1000000000, 1000000000] N.m, got 1e+300"),
    ("ServoMotor", 2, math.nan, "the state's angle_rad must be in"),
    ("ServoMotor", 3, -1.0, "the state's wander_t0_s must be in [0, 1e9] s, got -1.0"),
    ("ServoMotor", 4, 0.5, "the state's wander_step_index must be an integer in [0, 4096], got 0.5"),
    ("ServoMotor", 5, 20.0, "the state's wander_h_s must be -1 or in (0, 10] s, got 20.0"),
    ("PowderBrake", 0, 51.0, "the state's torque_Nm must be in [0, 50] N.m, got 51.0"),
    ("PowderBrake", 2, 2.0, "the state's fluctuation must be in"),
    ("PowderBrake", 5, 1e300, "the state's fluctuation_h_s must be -1 or in (0, 10] s, got 1e+300"),
])
def test_crafted_states_are_refused_naming_the_slot_and_its_range(name, slot, value, expected, native_fmus):
    inst = Instance(native_fmus[name])
    try:
        s = inst.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        state = s.getFMUstate()
        data = bytes(s.serializeFMUstate(state))
        before = _stepped(inst, 3)
        with pytest.raises(FMICallException):
            s.deSerializeFMUstate(bytes(_crafted(data, slot, value, len(inst.md.modelVariables))))
        assert expected in inst.log.text()
        for bad in (data[:-1], b"x" * len(data), data[:10]):
            with pytest.raises(FMICallException):
                s.deSerializeFMUstate(bytes(bad))
        assert "not a serialized state of this" in inst.log.text()
        # a crafted parameter: out of range in phase stepping
        n = len(inst.md.modelVariables)
        header = data.index(b"\n") + 1
        vr = 2 if name == "ServoMotor" else inst.vars["torque_Nm"].valueReference
        bad = data[:header + 16 + 8 * vr] + struct.pack("<d", 1e300) + data[header + 16 + 8 * vr + 8:]
        assert len(bad) == len(data) and n > vr
        with pytest.raises(FMICallException):
            s.deSerializeFMUstate(bytes(bad))
        assert "got 1e+300" in inst.log.text()
        s.setFMUstate(state)     # the instance still works, and from the saved state
        assert _stepped(inst, 3) == before
        s.freeFMUstate(state)
    finally:
        inst.close()


@pytest.mark.parametrize("name", gearte_native.MODELS)
def test_descriptions_are_self_contained(name, pythonfmu_fmus, native_fmus):
    """An FMU's user has no docs folder: no description in either build's modelDescription.xml (the
    model's, a variable's, an Enumeration item's) points to one (a docs/ path, a .md page) or to an
    issue number."""
    import re
    import zipfile

    for fmu in (pythonfmu_fmus[name], native_fmus[name]):
        xml = zipfile.ZipFile(fmu).read("modelDescription.xml").decode()
        texts = re.findall(r'description="([^"]*)"', xml)
        assert len(texts) > 10, fmu
        bad = [t for t in texts if re.search(r"docs/|\.md\b|\bissue\b", t, re.IGNORECASE)]
        assert not bad, (fmu, bad)


NAN, INF = float("nan"), float("inf")
#: parameter values a host may set before exitInitializationMode (which refuses them): non-finite,
#: beyond the declared range, at the range's ends
BRAKE_SETS_BEFORE_INIT = [{}, {"torque_Nm": NAN}, {"torque_Nm": INF}, {"torque_Nm": -INF}, {"torque_Nm": 80.0},
                          {"residual_torque_Nm": NAN}, {"residual_torque_Nm": -1.0}, {"omega_smooth_rad_s": NAN},
                          {"omega_smooth_rad_s": INF}, {"omega_smooth_rad_s": 0.0}, {"ripple_1x_frac": NAN},
                          {"ripple_2x_frac": INF}, {"ripple_1x_frac": 0.3, "ripple_phase_rad": NAN},
                          {"ripple_2x_frac": 0.2, "ripple_phase_rad": -INF}, {"fluctuation_rms_frac": NAN},
                          {"fluctuation_bandwidth_Hz": INF}, {"time_constant_s": NAN},
                          {"use_torque_ref": True, "torque_ref": 60.0}, {"use_torque_ref": True, "torque_ref": -2.0},
                          {"torque_Nm": NAN, "residual_torque_Nm": NAN, "ripple_1x_frac": NAN,
                           "ripple_phase_rad": INF, "omega_smooth_rad_s": NAN}]


def test_the_brake_torque_before_initialisation_is_defined(pythonfmu_fmus, native_fmus):
    """tau read before exitInitializationMode (instantiated, then in initialisation mode, at 10 rad/s)
    is the brake's output for its parameters pulled into their declared ranges, a NaN or infinite one
    read as its start value: a finite number, the same in both builds (the same operations, libm's
    sin/tanh aside: 1e-12 relative), never NaN or an error. With every parameter at its start value
    but a residual torque of 0.3 N.m (torque_Nm NaN: its start, 0) it is that drag x tanh(omega/omega_s)."""
    from gearte_physics.powder_brake import PowderBrake, PowderBrakeParameters

    def tau(fmu, values):
        inst = Instance(fmu)
        try:
            inst.set("omega", 10.0)
            for k, v in values.items():
                inst.set(k, v)
            vr = [inst.vars["tau"].valueReference]
            got = [inst.slave.getReal(vr)[0]]
            inst.slave.setupExperiment(startTime=0.0)
            inst.slave.enterInitializationMode()
            got.append(inst.slave.getReal(vr)[0])
            assert not [m for m in inst.log.messages if m[0] >= 3], inst.log.messages
            return got
        finally:
            inst.close()

    for values in BRAKE_SETS_BEFORE_INIT:
        py, nat = tau(pythonfmu_fmus["PowderBrake"], values), tau(native_fmus["PowderBrake"], values)
        assert all(math.isfinite(x) for x in py + nat), (values, py, nat)
        assert nat == pytest.approx(py, rel=1e-12, abs=0.0), (values, py, nat)
    brake = PowderBrake(PowderBrakeParameters(residual_torque_Nm=0.3))
    brake.initialise(0.0)
    drag = brake.output(10.0)
    assert 0.29 < drag <= 0.3
    for values in ({}, {"torque_Nm": NAN}, {"torque_Nm": -INF}):
        assert tau(native_fmus["PowderBrake"], {**values, "residual_torque_Nm": 0.3}) == [drag, drag], values


FAILURE_SIZE = 512   # the serialized state's last field: the failure's reason (src/fmu.h FAILURE_SIZE)


@pytest.mark.parametrize("name", gearte_native.MODELS)
def test_a_states_failure_reason_is_checked_and_repeated(name, native_fmus):
    """The serialized state ends with the reason of its failure (empty if none): a reason without a
    failure, a failure without a reason, or one with a control character are refused naming the slot; a
    failed step's state with its reason restores, and the refused doStep then says that reason."""
    inst = Instance(native_fmus[name])
    try:
        s = inst.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        state = s.getFMUstate()
        data = bytes(s.serializeFMUstate(state))
        header = data.index(b"\n") + 1
        assert data[-FAILURE_SIZE:] == bytes(FAILURE_SIZE)          # no failure: an empty reason, zeroed
        failed = data[:header + 12] + struct.pack("<I", 1) + data[header + 16:]   # step_failed = 1

        def with_reason(d, text):
            return d[:-FAILURE_SIZE] + text + bytes(FAILURE_SIZE - len(text))

        text = "a text of at most 511 bytes without control characters (the state records a failure)"
        for bad, rule in ((with_reason(data, b"x"), "empty (the state records no failure)"), (failed, text),
                          (with_reason(failed, b"at t=0 s:\nforged"), text),
                          (with_reason(failed, b"y" * FAILURE_SIZE), text)):
            n = len(inst.log.messages)
            with pytest.raises(FMICallException):
                s.deSerializeFMUstate(bad)
            assert inst.log.messages[n:] == [(3, f"deSerializeFMUstate refused: the state's failure reason must "
                                                 f"be {rule}")]
        tail = s.deSerializeFMUstate(data[:-1] + b"z")              # (bytes after the reason's end: ignored)
        s.setFMUstate(tail)
        assert bytes(s.serializeFMUstate(tail)) == data             # and zeroed again
        forged = s.deSerializeFMUstate(with_reason(failed, b"at t=0 s: the reason of this state"))
        s.setFMUstate(forged)
        with pytest.raises(FMICallException):
            s.doStep(0.0, 1e-4)
        assert ("refused: an earlier step failed (at t=0 s: the reason of this state); restore an FMU state or "
                "reset") in inst.log.text()
        s.setFMUstate(state)
        _stepped(inst, 2)
        for st in (state, tail, forged):
            s.freeFMUstate(st)
    finally:
        inst.close()


def test_instances_are_independent_across_threads(native_fmus):
    """Four instances stepped at once in four threads give the outputs each gives alone."""
    params = [{"wander_rms_rad_s": 0.2 * (i + 1), "wander_seed": i, "tau_start_Nm": 0.5 * i} for i in range(4)]

    def one(p):
        return run(native_fmus["ServoMotor"], p, {"omega": sine(60.0, 1.0, 5.0)}, stop_s=0.2)[0]

    alone = [one(p) for p in params]
    together = [None] * 4

    def work(i):
        together[i] = one(params[i])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(alone, together):
        assert np.array_equal(a, b)


def test_under_sanitize_check_the_sanitized_copy_runs():
    """Under gearte_native/sanitize_check.sh, the binaries that run are its sanitizer builds."""
    import os
    from pathlib import Path

    where = os.environ.get("GEARTE_SANITIZED_NATIVE")
    if not where:
        pytest.skip("not under fmu_src/gearte_native/sanitize_check.sh")
    assert gearte_native.HERE == Path(where).resolve()


@pytest.mark.parametrize("name", gearte_native.MODELS)
def test_mutated_states_are_refused_or_restored_and_step(name, native_fmus):
    """400 random mutations of a serialized state (bytes overwritten with random or huge values): each
    is refused with fmi2Error and a message, or restored, and then the instance steps with finite
    outputs or refuses to step with fmi2Error; never a crash (run under sanitize_check.sh: no UB)."""
    rng = np.random.default_rng(20)
    inst = Instance(native_fmus[name])
    try:
        s = inst.slave
        s.setupExperiment(startTime=0.0)
        if "omega" in inst.vars:     # ServoMotor, PowderBrake (GearPair: its default torques)
            inst.set("omega", 40.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        _stepped(inst, 50)
        state = s.getFMUstate()
        data = bytes(s.serializeFMUstate(state))
        header = data.index(b"\n") + 1
        refused = restored = 0
        specials = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e18, 5e-324, -0.0, 2.0 ** 31, -1.0]
        for _ in range(400):
            b = bytearray(data)
            if rng.random() < 0.5:   # a whole 8-byte slot set to a special value
                at = header + 16 + 8 * int(rng.integers(0, (len(data) - header - 16) // 8))
                b[at:at + 8] = struct.pack("<d", specials[int(rng.integers(len(specials)))])
            else:                    # random bytes anywhere after the header
                for _k in range(int(rng.integers(1, 4))):
                    b[int(rng.integers(header, len(b)))] = int(rng.integers(0, 256))
            try:
                st = s.deSerializeFMUstate(bytes(b))
            except FMICallException:
                refused += 1
                continue
            s.setFMUstate(st)
            s.freeFMUstate(st)
            restored += 1
            try:
                out = _stepped(inst, 2, t0=0.1)
                assert all(math.isfinite(v) for v in out)
            except FMICallException:
                pass
            s.setFMUstate(state)
        assert refused > 50 and restored > 50   # both kinds of mutation happened
        assert "deSerializeFMUstate refused" in inst.log.text()
        s.freeFMUstate(state)
    finally:
        inst.close()
