"""dsas-assist.fmu in fmpy: its validation of the model description, then fmpy's co-simulation master
driving it with the inputs of a `dsas run wind-gust` trace, against the running server and in the local
mode: the FMU's torques equal the trace's to 1e-9. The FMU is `target/fmu/dsas-assist.fmu` (`make fmu`)
or `$DSAS_FMU`."""

from __future__ import annotations

import csv
import os
import subprocess
import time
from concurrent import futures
from pathlib import Path

import grpc
import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

import dsas  # noqa: E402
from dsas.v1 import shared_control_pb2_grpc  # noqa: E402
from conftest import REPO, Server, binary  # noqa: E402

STATE = ["v_y", "r", "psi_l", "y_l", "delta", "delta_dot"]
#: The trace: the paper's Test 1 up to the end of the gust and 2 s of recovery (torques are 0 before 70 s).
DURATION_S = 78.0


@pytest.fixture(scope="module")
def fmu_path() -> Path:
    p = Path(os.environ.get("DSAS_FMU") or REPO / "target" / "fmu" / "dsas-assist.fmu")
    if not p.is_file():
        pytest.fail(f"{p} not found: make fmu (or set DSAS_FMU)")
    return p


@pytest.fixture(scope="module")
def trace(server: Server, gain_set: dsas.GainSet, tmp_path_factory: pytest.TempPathFactory) -> np.ndarray:
    """`dsas run wind-gust` through the server (the gain set of the session: the paper's problem)."""
    out = tmp_path_factory.mktemp("run")
    subprocess.run(
        [str(binary("DSAS_BIN", "dsas")), "run", "wind-gust", "--server", server.url, "--out", str(out)]
        + ["--duration", str(DURATION_S), "--no-plots", "--quiet"],
        check=True,
        timeout=240,
    )
    with open(out / "wind-gust" / "trace.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    cols = ["t", *STATE, "v_x", "driver_torque", "driver_state", "road_curvature", "assist_torque", "mu"]
    return np.array([[float(r[c]) for c in cols] for r in rows]), cols


def inputs_of(trace_and_cols) -> np.ndarray:
    """The recorded inputs as fmpy's input signal (a structured array with `time` first)."""
    data, cols = trace_and_cols
    names = ["time", *STATE, "v_x", "driver_torque", "driver_state", "curvature"]
    src = ["t", *STATE, "v_x", "driver_torque", "driver_state", "road_curvature"]
    sig = np.zeros(len(data), dtype=[(n, np.float64) for n in names])
    for n, s in zip(names, src):
        sig[n] = data[:, cols.index(s)]
    return sig


def test_fmpy_validates_the_fmu(fmu_path: Path) -> None:
    assert validate_fmu(str(fmu_path)) == []
    md = read_model_description(str(fmu_path))
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == "dsas_assist"
    names = {v.name: v for v in md.modelVariables}
    assert names["fault_code"].type == "Int32" and names["fault_code"].causality == "output"
    for n in [*STATE, "v_x", "driver_torque", "driver_state", "curvature"]:
        assert names[n].causality == "input", n


def _simulate(fmu_path: Path, trace_and_cols, start_values: dict) -> tuple[np.ndarray, float]:
    data, cols = trace_and_cols
    t_end = float(data[-1, 0])
    t0 = time.perf_counter()
    res = simulate_fmu(
        str(fmu_path),
        start_time=0.0,
        stop_time=t_end + 0.001,
        output_interval=0.001,
        input=inputs_of(trace_and_cols),
        start_values=start_values,
        output=["assist_torque", "mu", "fault_code", "outages"],
        fmi_type="CoSimulation",
    )
    return res, time.perf_counter() - t0


def _check_equal(res: np.ndarray, trace_and_cols) -> None:
    data, cols = trace_and_cols
    want = data[:, cols.index("assist_torque")]
    # Row k + 1 of the result is after doStep(t_k): the law on the inputs at t_k (held over the step).
    got = res["assist_torque"][1 : len(want) + 1]
    assert len(got) == len(want)
    assert np.all(res["fault_code"][1:] == 0) and np.all(res["outages"] == 0)
    assert np.max(np.abs(want)) > 1.0, "the gust makes the assistance work"
    assert np.max(np.abs(got - want)) <= 1e-9
    mu = data[:, cols.index("mu")]
    assert np.max(np.abs(res["mu"][1 : len(mu) + 1] - mu)) <= 1e-9


def test_the_fmu_in_fmpy_against_the_server_gives_the_trace_torques(
    fmu_path: Path, server: Server, gain_set: dsas.GainSet, trace
) -> None:
    res, wall = _simulate(
        fmu_path, trace, {"server_url": server.url, "gain_set_id": gain_set.id, "step_timeout": 2.0}
    )
    _check_equal(res, trace)
    print(f"fmpy + FMU (server): {len(res) - 1} doSteps in {wall:.2f} s, {wall / (len(res) - 1) * 1e6:.0f} us each")


def test_the_fmu_local_mode_gives_the_trace_torques(fmu_path: Path, gain_set: dsas.GainSet, trace, tmp_path) -> None:
    g = gain_set.save(tmp_path / "gain-set.json")
    res, wall = _simulate(fmu_path, trace, {"local": True, "gain_set_file": str(g)})
    _check_equal(res, trace)
    print(f"fmpy + FMU (local): {len(res) - 1} doSteps in {wall:.2f} s, {wall / (len(res) - 1) * 1e6:.0f} us each")


class _SilentStep(shared_control_pb2_grpc.SharedControlServicer):
    """Serves one gain set and a Step that never answers."""

    def __init__(self, g: dsas.GainSet) -> None:
        self.g = g

    def GetGainSet(self, request, context):  # noqa: N802
        return self.g.proto

    def Step(self, request_iterator, context):  # noqa: N802
        for _ in request_iterator:
            pass
        return iter(())


def test_a_late_reply_is_zero_torque_and_a_warning_never_a_blocked_master(
    fmu_path: Path, gain_set: dsas.GainSet, tmp_path
) -> None:
    srv = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
    shared_control_pb2_grpc.add_SharedControlServicer_to_server(_SilentStep(gain_set), srv)
    port = srv.add_insecure_port("127.0.0.1:0")
    srv.start()
    md = read_model_description(str(fmu_path))
    unzipped = fmpy.extract(str(fmu_path), unzipdir=str(tmp_path / "fmu"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    messages: list[tuple[int, bytes]] = []

    def log(env, status, category, message):
        messages.append((status, message))

    fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="dsas_assist", instanceName="late")
    try:
        fmu.instantiate(logMessage=log)
        fmu.setString([vr["server_url"]], [f"http://127.0.0.1:{port}"])
        fmu.setString([vr["gain_set_id"]], [gain_set.id])
        fmu.setFloat64([vr["step_timeout"], vr["connect_timeout"]], [0.05, 0.2])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.setFloat64([vr["y_l"], vr["v_x"]], [0.3, 15.0])
        t0 = time.monotonic()
        statuses = []
        for k in range(3):
            fmu.doStep(currentCommunicationPoint=0.001 * k, communicationStepSize=0.001)
            statuses.append(fmu.getInt32([vr["fault_code"], vr["outages"]]))
            assert fmu.getFloat64([vr["assist_torque"]]) == [0.0]
        elapsed = time.monotonic() - t0
        fmu.terminate()
    finally:
        fmu.freeInstance()
        srv.stop(0)
    assert statuses[-1] == [8, 3], statuses
    assert elapsed < 2.0, elapsed
    assert any(s == 1 and b"no reply in time" in m for s, m in messages), messages
