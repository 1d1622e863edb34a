"""The typed client against the real dsas-server (started by the `server` fixture on 127.0.0.1:0)."""

from __future__ import annotations

import dataclasses
import json
import math
import socket
import subprocess
import time
from concurrent import futures

import grpc
import numpy as np
import pytest

import dsas
from dsas.v1 import shared_control_pb2 as pb, shared_control_pb2_grpc

import reference_law
from conftest import Server, binary

X = np.array([0.05, -0.01, 0.004, 0.3, 0.002, -0.001])


def test_synthesize_returns_the_gain_set_as_arrays(client: dsas.Client, gain_set: dsas.GainSet) -> None:
    g = gain_set
    assert len(g.id) == 64
    assert g.gains.shape == (8, 6) and g.lyapunov_p.shape == (6, 6)
    assert np.allclose(g.lyapunov_p, g.lyapunov_p.T)
    assert np.all(np.linalg.eigvalsh(g.lyapunov_p) > 0)
    assert g.gamma > 0 and math.isclose(g.output_bound, math.sqrt(g.gamma), rel_tol=1e-12)
    assert g.wind_bound_n > 0 and g.certificate["x"].shape == (6, 6)
    # P = X^-1 (the certificate's X, original coordinates).
    assert np.allclose(g.lyapunov_p @ g.certificate["x"], np.eye(6), atol=1e-6)
    assert g.verification["passed"] is True
    # The server's cache: same problem, same id and arrays.
    again = client.synthesize(vehicle={}, design={})
    assert again.id == g.id and np.array_equal(again.gains, g.gains)
    got = client.get_gain_set(g.id)
    assert np.array_equal(got.gains, g.gains) and np.array_equal(got.lyapunov_p, g.lyapunov_p)
    assert g.id in [s.id for s in client.list_gain_sets()]


def test_gain_set_json_round_trips(gain_set: dsas.GainSet, tmp_path) -> None:
    p = gain_set.save(tmp_path / "g.json")
    back = dsas.GainSet.load(p)
    assert back.id == gain_set.id and np.array_equal(back.gains, gain_set.gains)
    assert back.problem == gain_set.problem


def test_bad_fields_raise_with_the_code_and_the_field(client: dsas.Client) -> None:
    with pytest.raises(dsas.InvalidArgument) as e:
        client.synthesize(vehicle={"massKg": -1.0})
    assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert e.value.field == "vehicle.mass_kg"
    assert "vehicle.mass_kg" in str(e.value)
    with pytest.raises(dsas.InvalidArgument) as e:
        client.get_gain_set("xyz")
    assert e.value.field == "id"
    with pytest.raises(dsas.NotFound) as e:
        client.get_gain_set("ab" * 32)
    assert e.value.code == grpc.StatusCode.NOT_FOUND and e.value.field is None
    with pytest.raises(dsas.DsasError) as e:
        client.synthesize(vehicle={"noSuchField": 1})
    assert e.value.field == "vehicle"


def test_step_equals_the_law_written_from_the_paper(client: dsas.Client, gain_set: dsas.GainSet) -> None:
    cases = [(X, 15.0, 0.0, 1.0), (2 * X, 22.0, 1.3, 0.6), (-X, 9.5, -3.0, 0.2), (40 * X, 12.0, 0.5, 1.0)]
    with client.assist(gain_set, step_timeout=5.0) as a:
        for k, (x, v, td, ds) in enumerate(cases):
            out = a.step(x, v_x=v, driver_torque=td, driver_state=ds, t=0.001 * k)
            ref = reference_law.evaluate(gain_set, x, v, td, ds)
            assert out.seq == k and out.fault == "" and out.fault_code == dsas.FaultCode.NONE
            for name in ("torque", "u", "u_sat", "mu", "theta_d", "lyapunov"):
                assert math.isclose(getattr(out, name), ref[name], rel_tol=1e-12, abs_tol=1e-12), (k, name)
            assert math.isclose(sum(out.memberships), 1.0, rel_tol=1e-12)
        assert a.outages == 0 and a.reconnects == 0
    assert cases[-1] and out.saturated, "the last case saturates (|u| > u_max)"


def test_bad_samples_get_a_fault_code_and_a_ramp_to_zero(client: dsas.Client, gain_set: dsas.GainSet) -> None:
    """The server's safety stage: every bad sample is a machine-readable fault naming the field, and the
    torque ramps to 0 (50 N m/s) from the last one answered, never a step."""
    with client.assist(gain_set, step_timeout=5.0) as a:
        good = a.step(X, v_x=15.0, driver_torque=0.0, driver_state=1.0, t=0.0)
        fast = a.step(X, v_x=60.0, driver_torque=0.0, driver_state=1.0, t=0.001)
        drowsy = a.step(X, v_x=15.0, driver_torque=0.0, driver_state=1.5, t=0.002)
        missing = a.step({"v_y": 0.0, "r": 0.0}, v_x=15.0, driver_torque=0.0, driver_state=1.0, t=0.003)
        no_ds = a.step(X, v_x=15.0, driver_torque=0.0, driver_state=None, t=0.004)
        nan = a.step([math.nan, 0, 0, 0, 0, 0], v_x=15.0, driver_torque=0.0, driver_state=1.0, t=0.005)
        back = a.step(X, v_x=15.0, driver_torque=0.0, driver_state=1.0, t=0.006)
        assert a.faults == 5 and a.outages == 0
    assert good.fault_code == dsas.FaultCode.NONE and abs(good.torque) > 0.5 and not good.ramping
    assert (fast.fault_code, fast.fault_field) == (dsas.FaultCode.SPEED_OUTSIDE_PREMISE, "v_x")
    assert (drowsy.fault_code, drowsy.fault_field) == (dsas.FaultCode.IMPLAUSIBLE_INPUT, "driver_state")
    assert (missing.fault_code, missing.fault_field) == (dsas.FaultCode.MISSING_INPUT, "state.psi_l")
    assert (no_ds.fault_code, no_ds.fault_field) == (dsas.FaultCode.MISSING_INPUT, "driver_state")
    assert (nan.fault_code, nan.fault_field) == (dsas.FaultCode.NON_FINITE_INPUT, "state.v_y")
    # Each faulty sample 1 ms later moves the torque 50 N m/s x 1 ms towards 0, never a step; after the
    # fault the torque returns towards the law's at the same rate.
    faulty = [fast, drowsy, missing, no_ds, nan]
    for k, o in enumerate(faulty, start=1):
        assert o.ramping and math.isclose(abs(o.torque), abs(good.torque) - 0.05 * k, abs_tol=1e-9), (k, o)
    assert back.fault_code == dsas.FaultCode.NONE and back.ramping
    assert math.isclose(abs(back.torque), abs(nan.torque) + 0.05, abs_tol=1e-9)


def test_unknown_gain_set_on_a_stream_raises_not_found(client: dsas.Client) -> None:
    with client.assist("cd" * 32) as a, pytest.raises(dsas.NotFound):
        a.step(X, v_x=15.0, driver_torque=0.0, driver_state=1.0)


def test_the_server_answers_the_routing_key_that_dsas_key_derives(
    client: dsas.Client, gain_set: dsas.GainSet, tmp_path
) -> None:
    # A law-only variant (sigma_1 of (11)): its own id, but the key of the Theorem 1 problem it shares
    # with the paper's design (answered without a synthesis).
    g = client.synthesize(driver={"sigma1": 2.5})
    assert g.routing_key == gain_set.id != g.id
    assert gain_set.routing_key == gain_set.id
    problem = tmp_path / "problem.json"
    problem.write_text(json.dumps(g.problem))
    out = subprocess.run(
        [str(binary("DSAS_BIN", "dsas")), "key", "--problem", str(problem)], capture_output=True, text=True, check=True
    )
    key, gid = out.stdout.split()[:2]
    assert (key, gid) == (g.routing_key, g.id)
    assert client.get_gain_set(g.id).routing_key == g.routing_key


def test_the_step_stream_carries_the_routing_key(client: dsas.Client, gain_set: dsas.GainSet) -> None:
    # The server checks a key that is sent: a wrong one is INVALID_ARGUMENT naming the header.
    wrong = dataclasses.replace(gain_set, routing_key="ab" * 32)
    with client.assist(wrong) as a, pytest.raises(dsas.InvalidArgument) as e:
        a.step(X, v_x=15.0, driver_torque=0.0, driver_state=1.0)
    assert e.value.field == "dsas-routing-key", e.value
    with client.assist(gain_set) as a:
        assert not a.step(X, v_x=15.0, driver_torque=0.0, driver_state=1.0).outage


def test_a_replica_without_the_gain_set_is_asked_to_synthesize_it(
    client: dsas.Client, gain_set: dsas.GainSet, tmp_path
) -> None:
    # A gain set made on one server, a Step session on another that has never seen it (a replica behind a
    # proxy after a failover): NOT_FOUND, Synthesize of the held problem there, the stream opened again
    # within the same sample.
    g = client.synthesize(design={"tau1Candidates": [0.8]})
    other = Server(tmp_path / "store")
    try:
        with dsas.Client(other.url) as c:
            # The re-Synthesize waits at most connect + step timeout: room for a synthesis on a busy
            # machine (it took 6 s once while another build ran; 5 s was too tight).
            with c.assist(g, connect_timeout=60.0) as a:
                out = a.step(X, v_x=15.0, driver_torque=0.0, driver_state=1.0)
            assert not out.outage and out.fault_code == dsas.FaultCode.NONE, out
            assert a.resyntheses == 1 and a.outages == 0
            assert [s.id for s in c.list_gain_sets()] == [g.id]
            # With only an id there is no problem to synthesise: NOT_FOUND stands (also by the keyword of
            # earlier versions).
            with c.assist(gain_set.id) as a, pytest.raises(dsas.NotFound):
                a.step(X, v_x=15.0, driver_torque=0.0, driver_state=1.0)
            assert a.resyntheses == 0
            with dsas.Assist(c, gain_set_id=gain_set.id) as a, pytest.raises(dsas.NotFound):
                a.step(X, v_x=15.0, driver_torque=0.0, driver_state=1.0)
    finally:
        other.stop()


class _Silent(shared_control_pb2_grpc.SharedControlServicer):
    """A Step that reads its requests and never answers."""

    def Step(self, request_iterator, context):  # noqa: N802 - gRPC's name
        for _ in request_iterator:
            pass
        return iter(())


def test_a_silent_server_gives_zero_torque_and_counted_outages_in_time(gain_set: dsas.GainSet) -> None:
    srv = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
    shared_control_pb2_grpc.add_SharedControlServicer_to_server(_Silent(), srv)
    port = srv.add_insecure_port("127.0.0.1:0")
    srv.start()
    try:
        with dsas.Client(f"http://127.0.0.1:{port}") as c, c.assist(
            gain_set, step_timeout=0.05, connect_timeout=0.05, backoff_min=0.05, backoff_max=0.1
        ) as a:
            t0 = time.monotonic()
            outs = [a.step(X, v_x=15.0, driver_torque=0.0, driver_state=1.0, t=0.001 * k) for k in range(5)]
            elapsed = time.monotonic() - t0
        assert all(o.torque == 0.0 and o.outage and o.fault_code == dsas.FaultCode.OUTAGE for o in outs)
        assert a.outages == 5 and a.first_outage is not None
        # One wait of connect + step timeout (0.1 s), then the backoff answers at once: never blocked.
        assert elapsed < 1.0, elapsed
    finally:
        srv.stop(0)


def test_no_server_at_all_is_an_outage_not_an_exception(gain_set: dsas.GainSet) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with dsas.Client(f"http://127.0.0.1:{port}") as c, c.assist(gain_set, step_timeout=0.05, connect_timeout=0.2) as a:
        out = a.step(X, v_x=15.0, driver_torque=0.0, driver_state=1.0)
    assert out.outage and out.torque == 0.0 and a.outages == 1


def test_the_bearer_token(tmp_path, gain_set: dsas.GainSet) -> None:
    s = Server(tmp_path / "store", "--auth-token", "s3cret")
    try:
        with dsas.Client(s.url) as c, pytest.raises(dsas.Unauthenticated) as e:
            c.list_gain_sets()
        assert e.value.code == grpc.StatusCode.UNAUTHENTICATED
        with dsas.Client(s.url, token="s3cret") as c:
            assert c.list_gain_sets() == []
    finally:
        s.stop()


def test_urls_are_checked() -> None:
    for bad in ["127.0.0.1:50051", "ftp://h:1", "http://nohost"]:
        with pytest.raises(ValueError, match="url"):
            dsas.Client(bad)


def test_step_request_carries_every_field(gain_set: dsas.GainSet) -> None:
    """What the session puts on the wire (a local check of the message, no server)."""
    seen: list[pb.StepRequest] = []

    class Echo(shared_control_pb2_grpc.SharedControlServicer):
        def Step(self, request_iterator, context):  # noqa: N802
            for r in request_iterator:
                seen.append(r)
                yield pb.StepResponse(seq=r.seq, memberships=[0.125] * 8)

    srv = grpc.server(futures.ThreadPoolExecutor(max_workers=2))
    shared_control_pb2_grpc.add_SharedControlServicer_to_server(Echo(), srv)
    port = srv.add_insecure_port("127.0.0.1:0")
    srv.start()
    try:
        with dsas.Client(f"http://127.0.0.1:{port}") as c, c.assist(gain_set) as a:
            a.step(X, v_x=15.0, driver_torque=0.5, driver_state=0.75, t=1.0)
            a.step(X, v_x=16.0, driver_torque=None, driver_state=0.5, curvature=0.002, t=1.001)
    finally:
        srv.stop(0)
    assert [r.seq for r in seen] == [0, 1]
    assert seen[0].gain_set_id == gain_set.id and seen[1].gain_set_id == ""
    assert (seen[0].v_x, seen[0].driver_torque, seen[0].driver_state, seen[0].t) == (15.0, 0.5, 0.75, 1.0)
    assert seen[0].state.y_l == X[3] and seen[0].state.delta_dot == X[5]
    # Absent stays absent (proto3 optional): no default is invented for a missing measurement.
    assert not seen[0].HasField("curvature") and seen[1].curvature == 0.002
    assert not seen[1].HasField("driver_torque") and seen[1].HasField("driver_state")
