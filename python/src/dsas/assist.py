"""The Step session: one ``dsas.v1.SharedControl/Step`` stream in lockstep (send sample ``seq``, wait for
its reply), with the Rust client's fail-safe.

Fail-safe: when the reply to a sample does not come within ``step_timeout`` (or the stream breaks, or the
server cannot be reached), :meth:`Assist.step` does not raise: it returns zero torque with
``fault_code == FaultCode.OUTAGE`` and counts the sample in :attr:`Assist.outages`. The stream is dropped
and re-opened on a later sample, not before an exponential backoff (``backoff_min`` doubling up to
``backoff_max``, wall clock), as ``dsas run --server`` does; :attr:`Assist.reconnects` counts the re-opened
streams."""

from __future__ import annotations

import enum
import math
import queue
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterator, Mapping, Sequence

import grpc

from dsas.errors import DsasError, ProtocolError, from_rpc_error
from dsas.v1 import shared_control_pb2 as pb

if TYPE_CHECKING:
    from dsas.gainset import GainSet

if TYPE_CHECKING:
    from dsas.client import Client

__all__ = ["Assist", "FaultCode", "StepOutput", "STATE_FIELDS"]

#: The state's order, ``x = [v_y, r, psi_l, y_l, delta, delta_dot]``.
STATE_FIELDS = ("v_y", "r", "psi_l", "y_l", "delta", "delta_dot")


class FaultCode(enum.IntEnum):
    """Why a sample got no (or a ramping) assistance: the ``dsas.v1.FaultCode`` enum. ``OUTAGE`` is the
    client's own: no answer in time."""

    NONE = 0
    NON_FINITE_INPUT = 1
    IMPLAUSIBLE_INPUT = 2
    MISSING_INPUT = 3
    SPEED_OUTSIDE_PREMISE = 4
    NON_FINITE_OUTPUT = 5
    STALE_SAMPLE = 6
    GAIN_SET_MISMATCH = 7
    OUTAGE = 8


#: Torque rate of the ramp to zero on an outage (and back), N m/s: the Rust client's and the server's
#: default (``dsas_control::safety::DEFAULT_RAMP_RATE``).
RAMP_RATE_NM_PER_S = 50.0
#: The longest time step one sample advances the ramp, s (``MAX_RAMP_STEP_S``).
MAX_RAMP_STEP_S = 0.1

#: The metadata header of a call's routing key (``dsas_proto::ROUTING_KEY_HEADER``): a proxy in front of
#: several replicas routes every call of one key to one replica.
ROUTING_KEY_HEADER = "dsas-routing-key"


def _fault_code(r: pb.StepResponse) -> FaultCode:
    return FaultCode(r.fault_code) if r.fault_code in FaultCode._value2member_map_ else FaultCode.IMPLAUSIBLE_INPUT


@dataclass(frozen=True)
class StepOutput:
    """The reply to one sample. ``torque`` is the assistance torque (N m) to apply: ``T_c = T_ff +
    mu(theta_d) sat(u)`` when all is well; on a fault (the server's safety stage) or an outage (no reply
    in time) it ramps to 0 at 50 N m/s, never a step (``fault``/``fault_code``/``fault_field`` say why,
    ``ramping`` is True while it moves, ``outage`` when the server did not answer)."""

    seq: int
    t: float
    torque: float
    u: float
    u_sat: float
    saturated: bool
    mu: float
    theta_d: float
    memberships: tuple[float, ...]
    lyapunov: float
    in_invariant_set: bool
    fault: str
    fault_code: FaultCode
    fault_field: str
    ramping: bool
    #: The feedforward part of ``torque`` (8c), N m (0 on a straight road).
    feedforward: float
    #: The curvature is beyond the gain set's ``kappa_max(v_x)``: the certificate does not cover it.
    beyond_curvature_bound: bool
    outage: bool
    #: Wall time of the round trip, s.
    latency_s: float

    @classmethod
    def from_proto(cls, r: pb.StepResponse, t: float, torque: float, ramping: bool, latency_s: float) -> "StepOutput":
        return cls(
            seq=r.seq,
            t=t,
            torque=torque,
            u=r.u,
            u_sat=r.u_sat,
            saturated=r.saturated,
            mu=r.mu,
            theta_d=r.theta_d,
            memberships=tuple(r.memberships),
            lyapunov=r.lyapunov,
            in_invariant_set=r.in_invariant_set,
            fault=r.fault,
            fault_code=_fault_code(r),
            fault_field=r.fault_field,
            ramping=ramping or r.ramping,
            feedforward=r.feedforward,
            beyond_curvature_bound=r.beyond_curvature_bound,
            outage=False,
            latency_s=latency_s,
        )

    @classmethod
    def outage_of(cls, seq: int, t: float, torque: float, why: str, latency_s: float) -> "StepOutput":
        return cls(
            seq=seq,
            t=t,
            torque=torque,
            u=0.0,
            u_sat=0.0,
            saturated=False,
            mu=0.0,
            theta_d=0.0,
            memberships=(),
            lyapunov=0.0,
            in_invariant_set=False,
            fault=why,
            fault_code=FaultCode.OUTAGE,
            fault_field="",
            ramping=torque != 0.0,
            feedforward=0.0,
            beyond_curvature_bound=False,
            outage=True,
            latency_s=latency_s,
        )


_CLOSE = object()

# Errors of opening a stream that waiting cannot cure (a wrong gain-set id or token): raised, not outages.
_CONFIGURATION_ERRORS = (
    grpc.StatusCode.INVALID_ARGUMENT,
    grpc.StatusCode.NOT_FOUND,
    grpc.StatusCode.UNAUTHENTICATED,
    grpc.StatusCode.PERMISSION_DENIED,
)


class _Stream:
    """One open Step call: requests go through a queue that gRPC's thread drains; a reader thread moves
    the replies into another queue, so that waiting for one reply can time out."""

    def __init__(self, stub: Any, metadata: Sequence[tuple[str, str]]) -> None:
        self.requests: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.replies: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.call = stub.Step(self._outbound(), metadata=metadata)
        self.reader = threading.Thread(target=self._read, name="dsas-step-reader", daemon=True)
        self.reader.start()

    def _outbound(self) -> Iterator[pb.StepRequest]:
        while True:
            r = self.requests.get()
            if r is _CLOSE:
                return
            yield r

    def _read(self) -> None:
        try:
            for r in self.call:
                self.replies.put(r)
            self.replies.put(DsasError("the server ended the Step stream", code=grpc.StatusCode.UNAVAILABLE))
        except grpc.RpcError as e:
            self.replies.put(from_rpc_error(e))
        except Exception as e:  # noqa: BLE001 - handed to the caller, never lost
            self.replies.put(DsasError(f"Step stream failed: {e}"))

    def exchange(self, req: pb.StepRequest, timeout: float) -> pb.StepResponse:
        self.requests.put(req)
        try:
            r = self.replies.get(timeout=timeout)
        except queue.Empty:
            raise TimeoutError(f"no reply within {timeout * 1e3:.0f} ms") from None
        if isinstance(r, Exception):
            raise r
        return r

    def close(self) -> None:
        self.requests.put(_CLOSE)
        self.call.cancel()


def _state_message(state: Any) -> pb.VehicleState:
    """``state`` (a sequence of 6 values in :data:`STATE_FIELDS` order, or a mapping by name) as the
    message. A missing entry (None, or absent from the mapping) is not sent: the server answers it with a
    ``MISSING_INPUT`` fault naming the field, never a silent 0."""
    if isinstance(state, Mapping):
        values = [state.get(k) for k in STATE_FIELDS]
    else:
        values = list(state)
        if len(values) != 6:
            raise ValueError(f"state: 6 values expected ({', '.join(STATE_FIELDS)}), got {len(values)}")
    return pb.VehicleState(**{k: float(v) for k, v in zip(STATE_FIELDS, values) if v is not None})


def _present(**fields: float | None) -> dict[str, float]:
    """The measurements that are present (None: absent, the server's ``MISSING_INPUT``)."""
    return {k: float(v) for k, v in fields.items() if v is not None}


class Assist:
    """A Step session with one gain set; use it as a context manager (``with client.assist(g) as a``).

    ``step_timeout`` bounds each round trip (s); ``connect_timeout`` bounds opening the stream and its
    first reply. The session keeps ``seq`` and, unless ``step`` is given ``t``, the time (s since the
    session opened; both must increase strictly within a stream)."""

    def __init__(
        self,
        client: "Client",
        gain_set: "GainSet | str | None" = None,
        step_timeout: float = 1.0,
        connect_timeout: float = 2.0,
        backoff_min: float = 0.1,
        backoff_max: float = 2.0,
        *,
        gain_set_id: str | None = None,
    ) -> None:
        # ``gain_set_id=`` is the keyword of earlier versions (an id only).
        if gain_set is None:
            if gain_set_id is None:
                raise TypeError("Assist needs gain_set (a GainSet or its id)")
            gain_set = gain_set_id
        elif gain_set_id is not None:
            raise TypeError("give gain_set or gain_set_id, not both")
        if not (step_timeout > 0 and connect_timeout > 0 and 0 < backoff_min <= backoff_max):
            raise ValueError("step_timeout and connect_timeout must be > 0, 0 < backoff_min <= backoff_max")
        self._client = client
        if isinstance(gain_set, str):
            self.gain_set_id, self._gain_set, self._routing_key = gain_set, None, None
        else:
            self.gain_set_id, self._gain_set, self._routing_key = gain_set.id, gain_set, gain_set.routing_key
        #: Streams refused with NOT_FOUND and answered with a Synthesize of the held problem.
        self.resyntheses = 0
        self.step_timeout = step_timeout
        self.connect_timeout = connect_timeout
        self.backoff_min = backoff_min
        self.backoff_max = backoff_max
        self._stream: _Stream | None = None
        self._next_attempt: float | None = None
        self._delay = 0.0
        self._streams_opened = 0
        self._seq = 0
        self._t0 = time.monotonic()
        # The outage ramp (the Rust client's TorqueRamp): the torque last applied, whether it is ramping,
        # and the time of the last sample.
        self._torque = 0.0
        self._engaged = False
        self._last_t: float | None = None
        self._dt = 0.0
        #: Samples that got no answer in time (the torque ramped towards zero).
        self.outages = 0
        #: Samples the server answered with a fault.
        self.faults = 0
        #: The first outage's reason.
        self.first_outage: str | None = None

    @property
    def reconnects(self) -> int:
        """Streams re-opened after a loss."""
        return max(self._streams_opened - 1, 0)

    def __enter__(self) -> "Assist":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """End the stream (also on leaving the ``with`` block)."""
        if self._stream is not None:
            self._stream.close()
            self._stream = None

    def _open(self, first: pb.StepRequest) -> pb.StepResponse:
        """A new stream and the answer to its first message. A replica that does not hold the gain set
        (``NOT_FOUND``, behind a proxy) is asked to ``Synthesize`` the held gain set's problem (it fills it
        from a peer or solves it) and the stream is opened once more, within the same sample."""
        try:
            return self._exchange_first(first)
        except DsasError as e:
            if e.code != grpc.StatusCode.NOT_FOUND or self._gain_set is None:
                raise
            self.close()
        self.resyntheses += 1
        p = self._gain_set.problem
        # Bounded like opening a stream (the fail-safe): a synthesis that outlasts it goes on on the server
        # and is stored, so a later attempt finds it.
        g = self._client.synthesize(
            vehicle=p.get("vehicle"),
            driver=p.get("driver"),
            design=p.get("design"),
            timeout=self.connect_timeout + self.step_timeout,
            routing_key=self._routing_key,
        )
        if g.id != self.gain_set_id:
            raise ProtocolError(f"Synthesize of the held problem answered gain set {g.id}, not {self.gain_set_id}")
        self._routing_key = g.routing_key or self._routing_key
        return self._exchange_first(first)

    def _exchange_first(self, first: pb.StepRequest) -> pb.StepResponse:
        key = self._routing_key
        metadata = tuple(self._client._metadata) + (((ROUTING_KEY_HEADER, key),) if key else ())
        self._stream = _Stream(self._client._stub, metadata)
        return self._stream.exchange(first, self.connect_timeout + self.step_timeout)

    def _lost(self, why: str) -> None:
        self.close()
        self._delay = self.backoff_min if self._delay == 0 else min(2 * self._delay, self.backoff_max)
        self._next_attempt = time.monotonic() + self._delay

    def step(
        self,
        state: Any,
        *,
        v_x: float | None,
        driver_torque: float | None,
        driver_state: float | None,
        curvature: float | None = None,
        t: float | None = None,
    ) -> StepOutput:
        """One sample: ``state`` ``[v_y, r, psi_l, y_l, delta, delta_dot]`` (or a mapping by name),
        longitudinal speed ``v_x`` (m/s), measured driver torque (N m), driver-state monitor output in
        [0, 1] (all required: None sends the field absent, which the server answers with a
        ``MISSING_INPUT`` fault, never a default), road ``curvature`` (1/m, > 0 left, the mean over the
        look-ahead window; None = a straight road) and the sample time ``t`` (s; default: seconds since
        the session opened). Never raises for
        the server's absence (see the module's fail-safe); raises :class:`DsasError` when the stream cannot
        be opened for a reason waiting cannot cure (``NOT_FOUND`` gain set, ``INVALID_ARGUMENT``,
        ``UNAUTHENTICATED``)."""
        seq = self._seq
        self._seq += 1
        if t is None:
            t = time.monotonic() - self._t0
        req = pb.StepRequest(
            seq=seq,
            t=float(t),
            state=_state_message(state),
            **_present(v_x=v_x, driver_torque=driver_torque, driver_state=driver_state, curvature=curvature),
        )
        dt = 0.0 if self._last_t is None else min(max(float(t) - self._last_t, 0.0), MAX_RAMP_STEP_S)
        self._last_t = float(t)
        self._dt = dt
        started = time.perf_counter()
        if self._stream is None:
            now = time.monotonic()
            if self._next_attempt is not None and now < self._next_attempt:
                return self._outage(
                    seq, t, f"disconnected, next attempt in {(self._next_attempt - now) * 1e3:.0f} ms", started
                )
            req.gain_set_id = self.gain_set_id
            try:
                r = self._open(req)
            except DsasError as e:
                self._lost(str(e))
                if e.code in _CONFIGURATION_ERRORS:
                    raise
                return self._outage(seq, t, f"{self._client.url}: {e}", started)
            except TimeoutError as e:
                self._lost(str(e))
                return self._outage(seq, t, f"{self._client.url}: {e}", started)
            self._streams_opened += 1
            self._delay = 0.0
            self._next_attempt = None
        else:
            try:
                r = self._stream.exchange(req, self.step_timeout)
            except (DsasError, TimeoutError) as e:
                self._lost(str(e))
                return self._outage(seq, t, f"{self._client.url}: {e}", started)
        if r.seq != seq:
            self._lost("out of order")
            return self._outage(seq, t, f"{self._client.url}: reply for seq {r.seq} to seq {seq}", started)
        torque, ramping = self._follow(r.assist_torque, self._dt)
        out = StepOutput.from_proto(r, t, torque, ramping, time.perf_counter() - started)
        if out.fault:
            self.faults += 1
        return out

    def _outage(self, seq: int, t: float, why: str, started: float) -> StepOutput:
        self.outages += 1
        if self.first_outage is None:
            self.first_outage = f"t = {t:.3f} s: {why}"
        return StepOutput.outage_of(seq, t, self._fall(self._dt), why, time.perf_counter() - started)

    def _fall(self, dt: float) -> float:
        """The outage ramp: towards 0 by at most ``RAMP_RATE_NM_PER_S * dt``."""
        step = RAMP_RATE_NM_PER_S * dt
        self._torque = 0.0 if abs(self._torque) <= step else self._torque - math.copysign(step, self._torque)
        self._engaged = True
        return self._torque

    def _follow(self, target: float, dt: float) -> tuple[float, bool]:
        """After an outage, towards the server's torque at the same rate until it meets it; then the
        server's torque unchanged."""
        if self._engaged:
            step = RAMP_RATE_NM_PER_S * dt
            if abs(target - self._torque) > step:
                self._torque += math.copysign(step, target - self._torque)
                return self._torque, True
            self._engaged = False
        self._torque = target
        return target, False
