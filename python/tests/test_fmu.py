"""The platoon FMU checked by FMPy, an importer the project did not write.

Run by tests/it/fmu.rs, which builds the FMU library, exports the FMU with
`platoon fmu export` and runs the offline scenarios; it passes their paths:

- PLATOON_FMU: the exported platoon.fmu (4 vehicles, policy paper)
- PLATOON_FAULTY_CSV, PLATOON_RECONFIGURED_CSV: timeseries.csv of
  `platoon scenario faulty|reconfigured --precision f64`
"""

import csv
import ctypes
import os

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Error,
)
from fmpy.validation import validate_fmu

FMU = os.environ["PLATOON_FMU"]
# the faulty scenario's fault: leader, front-left wheel, U_m (component 1),
# 60 V -> 25 V at 10 s
MAGNITUDE = 1.0 - 25.0 / 60.0
POLICY_NONE = 1


def offline(name):
    with open(os.environ[f"PLATOON_{name.upper()}_CSV"]) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) if r[k] else np.nan for r in rows]) for k in rows[0]}


def fault_input(t_on=10.0):
    dtype = [
        ("time", np.float64),
        ("veh1.wheel1.fault_on", np.bool_),
        ("veh1.wheel1.fault_component", np.int32),
        ("veh1.wheel1.fault_magnitude", np.float64),
    ]
    return np.array([(0.0, False, 1, MAGNITUDE), (t_on, True, 1, MAGNITUDE)], dtype=dtype)


def simulate(stop_time, interval, policy=None, fmu=FMU):
    start = {} if policy is None else {"policy": policy}
    return simulate_fmu(
        fmu,
        stop_time=stop_time,
        output_interval=interval,
        start_values=start,
        input=fault_input(),
        output=["veh1.X", "veh1.wheel1.r1", "veh1.wheel1.declared", "veh2.X", "gap1"],
    )


def assert_close(got, want, what):
    # 1e-9 relative; where the reference is 0, the same bits
    bad = np.abs(got - want) > 1e-9 * np.abs(want)
    assert not bad.any(), f"{what}: {np.flatnonzero(bad)[:5]} {got[bad][:5]} vs {want[bad][:5]}"


def test_validate_fmu_reports_no_problem():
    assert validate_fmu(FMU) == []
    md = read_model_description(FMU)
    names = {v.name: v for v in md.modelVariables}
    for n in ["veh1.X", "veh1.wheel1.r1", "veh1.wheel1.declared", "gap1", "traffic.flow",
              "collision", "lane_departure", "leader.U_cmd", "veh4.wheel4.fault_on", "policy", "dt"]:
        assert n in names, n
    assert names["veh1.X"].unit == "m" and names["veh1.X"].causality == "output"
    assert names["leader.U_cmd"].causality == "input" and names["leader.U_cmd"].start == "60.0"


def test_faulty_scenario_matches_offline():
    ref = offline("faulty")
    r = simulate(60.0, 0.01, policy=POLICY_NONE)
    assert len(r) == len(ref["t"])
    assert np.abs(r["time"] - ref["t"]).max() < 1e-9
    assert_close(r["veh1.X"], ref["veh1.X"], "veh1.X")
    assert_close(r["veh1.wheel1.r1"], ref["veh1.wheel1.r1"], "veh1.wheel1.r1")
    assert_close(r["veh2.X"], ref["veh2.X"], "veh2.X")
    # the fault is seen, after it was injected
    declared = r["time"][r["veh1.wheel1.declared"]]
    assert len(declared) and declared[0] > 10.0


def test_reconfigured_scenario_gives_the_readme_distance():
    ref = offline("reconfigured")
    r = simulate(60.0, 0.01)
    assert_close(r["veh1.X"], ref["veh1.X"], "veh1.X")
    assert round(float(r["veh1.X"][-1]), 2) == 339.16


def test_communication_steps_give_the_same_trajectory():
    runs = {h: simulate(12.0, h, policy=POLICY_NONE) for h in (0.001, 0.01, 0.1)}
    coarse = runs[0.1]
    for h, r in runs.items():
        every = int(round(0.1 / h))
        sub = r[::every]
        assert len(sub) == len(coarse), h
        for k in ["veh1.X", "veh1.wheel1.r1", "veh2.X"]:
            assert np.array_equal(sub[k], coarse[k]), (h, k)


class Logged:
    """An FMI logger that keeps the messages (FMPy's types, no proxy)."""

    def __init__(self):
        self.messages = []

        def log(env, instance, status, category, message):
            self.messages.append((status, message.decode()))

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(log)
        libc = ctypes.CDLL(None)
        libc.calloc.restype = ctypes.c_void_p
        libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
        libc.free.argtypes = [ctypes.c_void_p]
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)


def slave(unzipdir, name, logged=None):
    md = read_model_description(unzipdir)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate(callbacks=None if logged is None else logged.callbacks)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vr


@pytest.fixture(scope="module")
def unzipdir(tmp_path_factory):
    return extract(FMU, unzipdir=str(tmp_path_factory.mktemp("fmu")))


def run_low_level(fmu, vr, steps, fault):
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    if fault:
        fmu.setBoolean([vr["veh1.wheel1.fault_on"]], [True])
        fmu.setReal([vr["veh1.wheel1.fault_magnitude"]], [MAGNITUDE])
    fmu.exitInitializationMode()
    return fmu


def test_two_instances_share_no_state(unzipdir):
    a, vr = slave(unzipdir, "a")
    b, _ = slave(unzipdir, "b")
    run_low_level(a, vr, 0, fault=True)
    run_low_level(b, vr, 0, fault=False)
    xa, xb = [], []
    for k in range(300):
        t = k * 0.01
        a.doStep(currentCommunicationPoint=t, communicationStepSize=0.01)
        b.doStep(currentCommunicationPoint=t, communicationStepSize=0.01)
        xa.append(a.getReal([vr["veh1.X"]])[0])
        xb.append(b.getReal([vr["veh1.X"]])[0])
    a.terminate()
    a.freeInstance()
    # b alone afterwards, from a fresh instance: the same as beside a
    c, _ = slave(unzipdir, "c")
    run_low_level(c, vr, 0, fault=False)
    xc = []
    for k in range(300):
        c.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
        xc.append(c.getReal([vr["veh1.X"]])[0])
    assert xb == xc
    assert xa[-1] < xb[-1] - 0.1, "the faulty leader is slower"
    b.terminate()
    b.freeInstance()
    c.terminate()
    c.freeInstance()


def test_wrong_calls_return_error_with_a_message(unzipdir):
    logged = Logged()
    fmu, vr = slave(unzipdir, "wrong", logged)

    def refused(call, words):
        before = len(logged.messages)
        with pytest.raises(FMICallException) as e:
            call()
        assert e.value.status == fmi2Error
        new = [m for s, m in logged.messages[before:] if s == fmi2Error]
        assert new and all(w in new[-1] for w in words), (words, logged.messages[before:])

    refused(lambda: fmu.doStep(0.0, 0.01), ["fmi2DoStep", "ExitInitializationMode"])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    refused(lambda: fmu.doStep(0.0, 0.01), ["fmi2DoStep", "ExitInitializationMode"])
    fmu.exitInitializationMode()
    refused(lambda: fmu.doStep(0.0, -0.01), ["-0.01", "positive"])
    refused(lambda: fmu.doStep(0.0, 0.0), ["positive"])
    refused(lambda: fmu.doStep(0.0, 0.0015), ["0.0015", "whole number"])
    refused(lambda: fmu.doStep(0.0, float("nan")), ["whole number"])
    refused(lambda: fmu.doStep(0.5, 0.01), ["0.5", "FMU's time"])
    refused(lambda: fmu.getReal([99999]), ["unknown value reference 99999"])
    refused(lambda: fmu.setReal([99999], [1.0]), ["unknown value reference 99999"])
    refused(lambda: fmu.getReal([vr["policy"]]), ["Integer"])
    refused(lambda: fmu.setReal([vr["veh1.X"]], [1.0]), ["output"])
    refused(lambda: fmu.setReal([vr["dt"]], [0.002]), ["dt", "fixed parameter"])
    refused(lambda: fmu.setReal([vr["leader.U_cmd"]], [float("inf")]), ["leader.U_cmd", "finite"])
    # a wrong fault input is refused at the step it would act from
    fmu.setBoolean([vr["veh2.wheel3.fault_on"]], [True])
    fmu.setInteger([vr["veh2.wheel3.fault_component"]], [42])
    refused(lambda: fmu.doStep(0.0, 0.01), ["veh2.wheel3.fault_component", "42"])
    fmu.setInteger([vr["veh2.wheel3.fault_component"]], [1])
    fmu.setReal([vr["veh2.wheel3.fault_magnitude"]], [5.0])
    refused(lambda: fmu.doStep(0.0, 0.01), ["veh2.wheel3.fault_magnitude", "5"])
    fmu.setBoolean([vr["veh2.wheel3.fault_on"]], [False])
    # nothing broke: the instance steps on from where it was
    fmu.doStep(0.0, 0.01)
    fmu.doStep(0.01, 0.02)
    assert fmu.getReal([vr["veh1.X"]])[0] > 0.0
    fmu.terminate()
    refused(lambda: fmu.doStep(0.03, 0.01), ["fmi2DoStep", "Terminated"])
    fmu.freeInstance()


def test_do_step_past_the_stop_time_is_an_error(unzipdir):
    logged = Logged()
    # stopTime 0.0495 s: a step ending at 0.05 s is within half a step dt (0.001 s)
    fmu, vr = slave(unzipdir, "stop", logged)
    fmu.setupExperiment(startTime=0.0, stopTime=0.0495)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    for k in range(5):
        fmu.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
    x = fmu.getReal([vr["veh1.X"]])[0]
    for h in [0.001, 0.01]:
        before = len(logged.messages)
        with pytest.raises(FMICallException) as e:
            fmu.doStep(currentCommunicationPoint=0.05, communicationStepSize=h)
        assert e.value.status == fmi2Error
        new = [m for s, m in logged.messages[before:] if s == fmi2Error]
        assert new and "stopTime 0.0495" in new[-1], logged.messages[before:]
    # refused steps leave the state alone
    assert fmu.getReal([vr["veh1.X"]])[0] == x
    fmu.terminate()
    fmu.freeInstance()
    # without a stopTime the same steps go on; a stopTime before startTime is refused
    fmu, vr = slave(unzipdir, "nostop")
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    for k in range(7):
        fmu.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
    fmu.terminate()
    fmu.freeInstance()
    bad_log = Logged()
    fmu, vr = slave(unzipdir, "badstop", bad_log)
    with pytest.raises(FMICallException):
        fmu.setupExperiment(startTime=1.0, stopTime=0.5)
    fmu.freeInstance()
