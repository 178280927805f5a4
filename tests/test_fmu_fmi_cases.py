"""Hostile FMI call sequences against GearPair.fmu give statuses that mean what FMI 2.0 says, accept any
communication step, keep the FMU state safe and never crash the host. The cases: a refused fault, NaN
and huge inputs mid-run, a fixed parameter set after initialisation, a wrong GUID, a model-exchange
instantiation, bad value references and type mismatches, calls out of the FMI state machine's order;
reset and rerun, FMU state round trips (across a reset, before initialisation, between instances), two
instances in one process, garbage and pickle-payload serialized states; an unzip folder whose path
has spaces, a percent sign and non-ASCII characters; communication steps of every size (fresh and
mid-run, the trajectory of 1e-4 s steps at common points); parameters at and beyond their limits and
both fault forms (String, Integer).

The cases run in child processes (``tests/fmi_child.py``), a few per child, so a crash of the host
fails these tests instead of killing pytest. Statuses: 0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal.

Every case runs against both builds of GearPair.fmu (``build`` = pythonfmu, native); the native one
packs the binaries of the imported gearte_native (its ASan/UBSan copy under
``fmu_src/gearte_native/sanitize_check.sh``). Where the two differ by design (the FMU state's format:
JSON against binary; a String beyond the native slot's 1023 bytes, refused at fmi2SetString), the
test says so and asserts each build's own form.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

CHILD = Path(__file__).with_name("fmi_child.py")
OK, ERROR = 0, 3
BATCHES = {   # cases per child process (the unzip-folder case first in its own: it loads the physics)
    "unzip": ["unzip_dir_with_space_percent_non_ascii"],
    "status": ["bad_fault_status", "bad_fault_tooth", "nan_inputs_midrun", "huge_inputs_midrun", "step_sizes",
               "fixed_param_after_init", "wrong_guid", "model_exchange", "misuse_values", "misuse_sequence"],
    "state": ["reset_rerun", "state_roundtrip", "failure_reason_in_state", "state_across_reset", "state_before_init",
              "state_cross_instance", "two_instances", "deserialize_garbage", "deserialize_malicious",
              "state_crafted"],
    "steps": ["fresh_step_sizes", "same_trajectory", "params", "housing_modes_refusals", "stiff_modes"],
    "limits": ["parameter_limits"],
}


def run_child(fmu, cases, timeout=300):
    env = dict(os.environ, GEARTE_FMI_STDERR="0")
    proc = subprocess.run([sys.executable, str(CHILD), str(fmu), *cases], capture_output=True, text=True,
                          timeout=timeout, env=env)
    out, current = {}, None
    for line in proc.stdout.splitlines():
        if line.startswith("=== CASE "):
            current = line[len("=== CASE "):]
            out[current] = {"log": ""}
        elif line.startswith("RESULT ") and current:
            out[current].update(json.loads(line[len("RESULT "):]))
        elif current:
            out[current]["log"] += line + "\n"
    assert proc.returncode == 0 and proc.stdout.rstrip().endswith("SURVIVED"), \
        f"host process died (rc {proc.returncode}):\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
    return out


@pytest.fixture(scope="module", params=["pythonfmu", "native"])
def cases(request):
    paths = request.getfixturevalue("fmu_paths" if request.param == "pythonfmu" else "native_fmu_paths")
    res = {"build": request.param}
    for batch in BATCHES.values():
        res.update(run_child(paths["GearPair"], batch))
    return res


# ------------------------------------------------------------------------------- statuses, inputs, state
def test_bad_fault_is_an_error_at_exit_initialization_and_reset_recovers(cases):
    c = cases["bad_fault_status"]
    assert c["exit"] == ERROR and c["steps"] == [ERROR] * 3
    assert "parameter fault='crack:150' is invalid" in c["log"] and "(0, 100] %" in c["log"]
    assert c["reset"] == OK and c["again"] == OK and c["ok"] == [OK] * 3 and c["te"] > 1e-6


def test_a_malformed_fault_tooth_or_level_is_refused_naming_the_text_and_range(cases):
    """'crack:50@' (nothing after '@') and the other malformed teeth are refused by both builds with the
    one message naming the text and the table2 pinion's teeth, never read as tooth 0; an empty level
    likewise by the level's message."""
    c = cases["bad_fault_tooth"]
    for text, (exit_st, step_st) in c["statuses"].items():
        assert exit_st == ERROR and step_st == ERROR, text
    for text in ("crack:50@", "crack:50@x", "crack:50@-1", "crack:50@1.5", "crack:50@19"):
        assert (f"parameter fault={text!r} is invalid: fault must be <fault>@<tooth> with the tooth an integer "
                f"in [0, 18] (pinion teeth), got {text!r}") in c["log"], text
    assert "parameter fault='crack:@2' is invalid: crack level must be a number (percent), got ''" in c["log"]
    assert "parameter fault='crack::50' is invalid: crack level must be a number (percent), got ':50'" in c["log"]


def test_nonfinite_inputs_are_refused_with_error_and_the_old_value_kept(cases):
    c = cases["nan_inputs_midrun"]
    assert c["before"] == [OK] * 50
    for b in c["bad"]:
        assert b == {"set": ERROR, "kept": 10.0, "next": ERROR, "finite_again": OK}
    assert c["load"] == ERROR and c["load_step"] == ERROR
    assert c["recovered"] == [OK] * 50 and c["finite"]
    assert "input tau_in must be a finite number (N.m), got nan" in c["log"]


def test_divergence_is_an_error_until_reset(cases):
    c = cases["huge_inputs_midrun"]
    assert c["diverged"] == ERROR and c["still"] == [ERROR] * 3
    assert "omega_in must stay within +-10000 rad/s (model range)" in c["log"]
    if cases["build"] == "pythonfmu":   # (the native message names the bound alone, not the exception)
        assert "diverged" in c["log"]
    assert c["reset"] == OK and c["again"] == OK and c["ok"] == [OK] * 20 and c["te"] > 1e-6


def test_a_refused_step_repeats_the_first_failures_reason(cases):
    """After a failed doStep every refused doStep says why: the first failure's time and reason; after a
    failed initialisation every doStep repeats the refusal. Still fmi2Error; a reset instance steps
    again. (The native FMU state carries the reason too: tests/test_native_fmu.py.)"""
    c = cases["failure_reason_in_state"]
    assert c["diverged"] == ERROR and c["still"] == [ERROR, ERROR]
    assert c["reset"] == OK and c["again"] == OK and c["ok"] == [OK] * 5
    refused = c["log"].split("MARK refused")[1].split("MARK reset")[0]
    lines = [ln for ln in refused.splitlines() if "refused: an earlier step failed" in ln]
    assert len(lines) == 2, refused
    for line in lines:
        assert "doStep at t=0.0021 s refused: an earlier step failed (at t=0.002 s: " in line, line
        assert "omega_in must stay within +-10000 rad/s (model range)" in line, line
        assert line.endswith("); restore an FMU state or reset"), line
    bad = cases["bad_fault_status"]["log"]
    assert "doStep at t=0 s refused: initialisation failed: parameter fault='crack:150' is invalid" in bad


def test_bad_step_sizes_are_refused_and_the_state_kept_good_ones_advance(cases):
    c = cases["step_sizes"]
    for h, r in c["bad"].items():
        assert r == {"status": ERROR, "unchanged": True}, h
    assert "communicationStepSize must be in (0, 10] s" in c["log"]
    for h, r in c["good"].items():
        assert r["status"] == OK
        # the pinion turned by omega * h (600 rpm, nearly constant speed)
        assert r["dtheta"] == pytest.approx(r["omega"] * float(h), rel=2e-3), h


def test_fixed_parameters_outputs_and_unknown_references_are_errors(cases):
    c = cases["fixed_param_after_init"]
    assert c["fault"] == ERROR and c["mu"] == ERROR and c["values"] == [0.0, "healthy"]
    assert c["bad_vr"] == ERROR and c["set_output"] == ERROR and c["ok"] == [OK, OK]
    assert "parameter fault is fixed" in c["log"] and "parameter mu is fixed" in c["log"]
    assert "value reference 9999 is not a Real variable" in c["log"]
    assert "'TE' is a Real output" in c["log"]


def test_reset_rerun_reproduces_and_reset_restores_start_values(cases):
    c = cases["reset_rerun"]
    assert c["statuses"] == [OK] and c["reset"] == OK
    assert c["identical"] and c["fault_after_reset"] == "healthy" and c["healthy_differs"]


def test_state_round_trips_through_get_set_and_serialize_and_after_divergence(cases):
    c = cases["state_roundtrip"]
    assert c["get_set"] and c["serialize"]
    assert c["diverged"] == ERROR and c["restored"] == [OK] and c["after_divergence"]
    if cases["build"] == "native":   # a fixed binary layout, no code
        assert c["head"].startswith("GEARTE-NATIVE-FMUSTATE/1 GearPai")   # (32 bytes)
    else:
        assert c["head"].startswith("GEARTE-FMUSTATE/1\n{")   # plain JSON, no pickle


def test_crafted_states_are_refused_with_error_and_the_instance_keeps_its_state(cases):
    """A serialized state that is valid JSON but holds a value the model cannot have (theta NaN, a
    segment base of 1e300, wrong lengths, negative or huge indices, wrong types, missing keys) or is
    not a state at all (truncated, not UTF-8) is refused at deSerializeFMUstate or setFMUstate with
    fmi2Error and a message naming what is wrong; the instance stays where it was (outputs unchanged,
    the next 50 steps identical to those of the good state)."""
    c = cases["state_crafted"]
    assert len(c["crafted"]) >= (28 if cases["build"] == "native" else 45)
    for name, r in c["crafted"].items():
        assert r == {"status": ERROR, "unchanged": True}, name
    assert c["statuses"] == [OK] and c["same_as_before"]
    log = c["log"]
    if cases["build"] == "native":   # the binary layout's slots (fmi_child._crafted_states_native)
        for text in ("theta_p", "omega_p", "x_p", "simulator state length", "parameter mu", "points_per_mesh",
                     "not a serialized state of this GearPair"):
            assert text in log, text
        return
    for text in ("theta_p must be finite, got nan", "segment base must be a whole number of revolutions",
                 "segment index must be an integer in [0, 37], got -1.0", "contact configuration must be one of",
                 "stiff-mode lags", "parameter mu must be in [0, 0.99], got 5.0", "must be a text, got 3",
                 "keys are wrong (missing ['model']", "serialized FMU state is corrupt"):
        assert text in log, text
    assert "Traceback" not in log


def test_state_restores_after_reset(cases):
    c = cases["state_across_reset"]
    assert c == {**c, "reset": OK, "set": OK, "statuses": [OK], "identical": True}


def test_state_from_initialization_mode_restores_that_phase(cases):
    c = cases["state_before_init"]
    assert c["set"] == OK and c["step_in_init"] == ERROR      # back in initialisation mode
    assert c["exit_again"] == OK and c["ok"] == OK and c["te"] > 1e-6


def test_state_of_another_instance_is_applied_whole_and_bad_states_refused(cases):
    c = cases["state_cross_instance"]
    # instance B (broken) takes A's (healthy) state: parameters, model and all
    assert c["set"] == OK and c["fault_b"] == "healthy" and c["same_trajectory"]
    # a state the model cannot take, and one of another FMU: refused, instance unchanged
    assert c["bad_set"] == ERROR and c["unchanged"] and c["after"] == [OK] * 3
    assert c["other_set"] == ERROR
    if cases["build"] == "native":   # refused when deserialized: every slot is checked there
        assert "deSerializeFMUstate refused" in c["log"] and "not a serialized state of this GearPair" in c["log"]
    else:
        assert "setFMUstate refused" in c["log"] and "belongs to FMU 'ServoMotor:0000'" in c["log"]


def test_two_instances_are_independent(cases):
    c = cases["two_instances"]
    assert c["max_diff"] > 1e-6 and c["solo_equals_b"]


def test_garbage_and_pickles_are_refused_without_running_them(cases):
    assert cases["deserialize_garbage"]["status"] == ERROR and cases["deserialize_garbage"]["step"] == OK
    c = cases["deserialize_malicious"]
    assert c["status"] == [ERROR, ERROR] and not c["executed"] and c["step"] == OK


# ------------------------------------------------------------------------------- misuse
def test_wrong_guid_is_refused_at_instantiation(cases):
    c = cases["wrong_guid"]
    assert not c["instantiated"]
    assert "fmi2Instantiate: fmuGUID must be this FMU's " in c["log"]   # (both builds' text)


def test_model_exchange_is_refused_at_instantiation(cases):
    c = cases["model_exchange"]
    assert c["null"]
    assert ("co-simulation FMU, fmuType must be fmi2CoSimulation" if cases["build"] == "native"
            else "co-simulation only") in c["log"]


def test_value_misuse_is_an_error(cases):
    c = cases["misuse_values"]
    assert c == {**c, "get_real_999": ERROR, "set_output": ERROR, "get_string_on_real": ERROR,
                 "get_integer_on_real": ERROR, "ok": OK}


def test_illegal_call_sequences_are_errors(cases):
    c = cases["misuse_sequence"]
    assert c == {**c, "before": ERROR, "in_init": ERROR, "enter_twice": ERROR, "exit_twice": ERROR,
                 "setup_late": ERROR, "ok": OK}


def test_runs_from_an_unzip_folder_with_space_percent_and_non_ascii(cases):
    c = cases["unzip_dir_with_space_percent_non_ascii"]
    assert c["statuses"] == [OK] * 10 and c["te"] > 1e-6
    if cases["build"] == "native":   # no resources: the physics is in the binary
        assert c["physics_package"].startswith("gearte native (C99) build")
    else:
        assert "dir with space %20 ü/resources/gearte_physics" in c["physics_package"]


# ------------------------------------------------------------------------------- step sizes
@pytest.mark.parametrize("h", ["0.02", "1.0", "1e-09", "3.7e-05", "0.005"])
def test_any_step_size_on_a_fresh_instance(cases, h):
    r = cases["fresh_step_sizes"]["results"][h]
    assert r["status"] == OK and r["next"] == OK
    assert 1e-6 < r["te"] < 1e-4 and r["omega"] == pytest.approx(62.83, rel=0.01)


@pytest.mark.parametrize("h", ["0.001", "0.005", "0.00025", "0.00037", "3.7e-05", "0.2"])
def test_communication_step_gives_the_1e4_trajectory(cases, h):
    r = cases["same_trajectory"]["results"][h]
    assert r["statuses"] == [OK] and r["points"] >= 1
    if round(float(h) / 1e-4, 9).is_integer():
        assert r["max_rel_err"] == 0.0        # whole nominal sub-steps: the same arithmetic
    else:
        assert r["max_rel_err"] < 1e-3        # ends with a shorter sub-step: within 0.1 %


# ------------------------------------------------------------------------------- parameters
def test_refused_parameters_make_simulate_fmu_raise(cases):
    r = cases["params"]["results"]
    for name in ("mu_5", "crack_150", "both_fault_forms", "pitting_by_integers_bad"):
        assert r[name]["raised"] == ERROR and "ExitInitializationMode" in r[name]["where"], name
    assert r["tau_in_nan"]["raised"] == ERROR and "SetReal" in r["tau_in_nan"]["where"]
    log = cases["params"]["log"]
    assert "parameter mu must be in [0, 0.99], got 5.0" in log
    assert "fault_class = 2 (crack) already chooses the fault" in log
    assert "fault_class=3 (pitting), fault_severity=40" in log


def test_a_step_that_fails_inside_the_model_is_an_error_never_silent(cases):
    # c_bearing = 1000 N.s/m, about three times the presets' 292-314: whatever the model does, the host gets a finite
    # result or an error, never zeros
    r = cases["params"]["results"]["c_bearing_1000"]
    assert (r["raised"] is None and r["finite"] and r["rows"] == 201) or r["raised"] == ERROR


def test_housing_modes_refused_in_one_bounded_line_naming_mode_field_or_seat(cases):
    """A mode set whose seat is 1.7e11 x softer than its bearing (it stepped 3.9 ms, then a traceback),
    a 4.5 MB text (was echoed twice, whole), f=1_600 and full-width digits (float() takes both) and a
    bad text with housing = 0 (was ignored): each refused at exitInitializationMode with fmi2Error in
    one log line of bounded length; a soft seat within the bound runs."""
    c = cases["housing_modes_refusals"]
    r = c["results"]
    logs = {}
    for block in c["log"].split("--- ")[1:]:
        name, _, rest = block.partition("\n")
        logs[name] = [ln for ln in rest.splitlines() if ln.strip()]
    native = cases["build"] == "native"
    for name in ("absurd", "absurd_one_way", "huge", "huge_number", "underscore", "full_width", "off_but_bad"):
        lines = logs[name]
        assert all(ln.startswith(("[", "LOG")) for ln in lines), (name, lines)   # status-tagged, no traceback
        if native and name in ("huge", "huge_number"):   # beyond the native slot: refused at fmi2SetString
            assert r[name]["set"] == ERROR, r[name]
            first = next(ln for ln in lines if "setString" in ln or "at most 1023 bytes" in ln)
            assert "housing_modes" in first and "at most 1023 bytes natively" in first and len(first) < 1500
            continue
        assert r[name]["set"] == OK and r[name]["exit"] == ERROR and r[name]["steps"] == [ERROR, ERROR], \
            (name, r[name])
        first = next(ln for ln in lines if "exitInitializationMode" in ln)
        assert "housing_modes" in first and len(first) < 1500, (name, len(first))
    absurd = next(ln for ln in logs["absurd"] if "exitInitializationMode" in ln)
    assert "seat along y_p" in absurd and "0.001 x its bearing's" in absurd and "mode 1" in absurd
    if not native:
        assert "characters)" in next(ln for ln in logs["huge"] if "exitInitializationMode" in ln)
    for name in ("underscore", "full_width"):
        assert "mode 1: f must be in [10, 100000] Hz" in next(ln for ln in logs[name] if "exitInit" in ln)
    assert "housing = 0 does not use it" in next(ln for ln in logs["off_but_bad"] if "exitInit" in ln)
    assert r["soft_but_valid"]["exit"] == OK and r["soft_but_valid"]["steps"] == [OK, OK]


def test_stiff_modes_that_cannot_be_projected_are_refused_at_initialisation(cases):
    """Equal 1 g masses on 1e7 N.s/m bearings (degenerate real modes at -1e10 1/s, whose slow-manifold
    projection cannot be built: the accelerations would be wrong) are refused at exitInitializationMode
    with fmi2Error by both builds, naming the parameters and the way out, and every doStep after it is an
    error; a 2 g gear separates the modes: the pythonfmu build runs it (finite outputs), the native build
    refuses it as it refuses every stiff set."""
    r, log = cases["stiff_modes"]["results"], cases["stiff_modes"]["log"]
    eq, uneq = r["equal_masses"], r["unequal_masses"]
    assert eq["exit"] == ERROR and eq["steps"] == [ERROR] * 3
    if cases["build"] == "pythonfmu":
        for text in ("parameters c_bearing = 1e+07 N.s/m, k_bearing = 6.56e+07 N/m, m_p = 0.001 kg, m_g = 0.001 "
                     "kg, zeta_mesh = 0.07 give stiff modes that cannot be projected",
                     "not separable (degenerate eigenvalues",
                     "allowed: every real rate below 5/h: the bearings' fast rate ~c_bearing/m (c_bearing < 50 N.s/m"):
            assert text in log, text
        assert uneq == {"exit": OK, "steps": [OK] * 3, "finite": True}
    else:
        refusals = [ln for ln in log.splitlines() if "not available natively" in ln]
        assert sum("exitInitializationMode: the parameters" in ln for ln in refusals) == 2, refusals
        assert sum("refused: initialisation failed: the parameters" in ln for ln in refusals) == 6, refusals
        assert "c_bearing = 1e+07 N s/m" in log
        assert uneq["exit"] == ERROR and uneq["steps"] == [ERROR] * 3


def test_integer_alternatives_choose_the_same_fault_and_preset(cases):
    r = cases["params"]["results"]
    assert r["crack_50"]["raised"] is None and r["crack_50_by_integers"]["raised"] is None
    assert r["crack_50_by_integers"]["te"] == r["crack_50"]["te"]
    assert r["rig_by_id"]["te"] == r["rig"]["te"] and r["rig"]["te"] != r["crack_50"]["te"]
    # the Integer fault's own ranges are named, in its own terms (table2 pinion: 19 teeth)
    for name in ("crack_tooth_beyond_pinion", "crack_without_severity"):
        assert r[name]["raised"] == ERROR and "ExitInitializationMode" in r[name]["where"], name
    log = cases["params"]["log"]
    assert "parameter fault_tooth must be in [0, 18] (a tooth of the 19-tooth pinion), got 19" in log
    assert "parameter fault_severity must be in (0, 100] % for fault_class crack, got 0.0" in log


#: declared ends the native build refuses at exitInitializationMode ("not available natively": their
#: bearings' overdamped modes need the slow-manifold projection, which is Python only)
NOT_NATIVE_ENDS = {"zeta_mesh max", "c_bearing max"}


def test_every_declared_parameter_limit_is_usable_and_beyond_it_refused_by_name(cases):
    """Each Real/Integer parameter at its declared min and max (from modelDescription.xml, both
    presets) initialises and steps 1e-3 s with finite outputs; a value just outside either end, and
    the absurd values once accepted (E = 1 Pa, a 1e-12 m face width, m_p = I_p = 1e-300, nu = 0.5,
    omega_in_start = 1e4 rad/s), are refused at exitInitializationMode with a message naming the
    parameter and its range, integers printed as integers."""
    c = cases["parameter_limits"]
    ends = {k: v for k, v in c["limits"].items() if " min " in k or " max " in k}
    outside = {k: v for k, v in c["limits"].items() if k not in ends}
    assert len(ends) >= 90 and len(outside) >= 50
    for k, v in ends.items():
        if cases["build"] == "native" and k.rsplit(" ", 2)[0] in NOT_NATIVE_ENDS:
            assert v == [ERROR, None, None], k   # refused at exitInitializationMode as not native
            continue
        assert v == [OK, OK, True], k
    if cases["build"] == "native":
        assert c["log"].count("not available natively") >= 2 * len(NOT_NATIVE_ENDS)
    for k, v in outside.items():
        assert v == [ERROR], k
    log = c["log"]
    for text in ("parameter E must be 0 (= from preset) or in [1e+09, 1e+12] Pa, got 1.0",
                 "parameter width_p must be 0 (= from preset) or in [0.0001, 1] m, got 1e-12",
                 "parameter m_p must be 0 (= from preset) or in [0.001, 10000] kg, got 1e-300",
                 "parameter nu must be 0 (= from preset) or in [0.1, 0.49], got 0.5",
                 "parameter omega_in_start must be in [-5000, 5000] rad/s, got 10000.0",
                 "parameter z_p must be 0 (= from preset) or in [18, 200], got 201",
                 "parameter mounting must be in [0, 2147483647]"):
        assert text in log, text
    assert "2.14748e+09" not in log


def test_a_refused_long_text_keeps_the_native_fmu_from_stepping(cases):
    """A String beyond the native 1023-byte slot is refused at fmi2SetString (fmi2Error, logged), and
    the refusal is remembered until the parameter is set again: a host that goes on past that error is
    refused at exitInitializationMode and at every doStep, each naming the parameter (as the pythonfmu
    build, which holds such a text and refuses it there), never initialised with the previous value."""
    if cases["build"] != "native":
        pytest.skip("the pythonfmu build holds any text: test_housing_modes_refused_... covers it")
    for name in ("huge", "huge_number"):
        r = cases["housing_modes_refusals"]["results"][name]
        assert r["set"] == ERROR and r["exit"] == ERROR and r["steps"] == [ERROR, ERROR], (name, r)
    log = cases["housing_modes_refusals"]["log"]
    huge = log.split("--- huge\n")[1].split("--- ")[0]
    exit_line = next(ln for ln in huge.splitlines() if "exitInitializationMode" in ln)
    step_line = next(ln for ln in huge.splitlines() if "doStep" in ln)
    for line in (exit_line, step_line):
        assert "parameter housing_modes must be a text of at most 1023 bytes natively" in line, line
