"""The typed client of ``dsas.v1.SharedControl``."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping
from urllib.parse import urlparse

import grpc
from google.protobuf import json_format

from dsas.assist import ROUTING_KEY_HEADER, Assist
from dsas.errors import DsasError, ProtocolError, from_rpc_error
from dsas.gainset import GainSet, GainSetSummary
from dsas.v1 import problem_pb2, shared_control_pb2 as pb, shared_control_pb2_grpc

__all__ = ["Client"]

# Gain sets carry their certificate: allow the server's own message limit (4 MiB by default) and more.
_MAX_MESSAGE = 64 * 1024 * 1024


def _message(cls: type, value: Any, name: str) -> Any:
    """``value`` (a dict with proto field names or proto3 JSON names, or the message) as a ``cls``."""
    if value is None or isinstance(value, cls):
        return value
    if not isinstance(value, Mapping):
        raise TypeError(f"{name}: a dict or a {cls.__name__}, got {type(value).__name__}")
    msg = cls()
    try:
        json_format.ParseDict(dict(value), msg)
    except json_format.ParseError as e:
        raise DsasError(f"{name}: {e}", code=grpc.StatusCode.INVALID_ARGUMENT, field=name) from None
    return msg


class Client:
    """A connection to a dsas server.

    ``url`` is ``http://host:port`` (plaintext) or ``https://host:port`` (TLS; ``tls`` then is a path to a
    PEM CA certificate, or the PEM bytes, or None for the system roots). ``token`` is sent as
    ``authorization: Bearer TOKEN``. ``timeout`` bounds each unary call (s); a synthesis that is not cached
    can take a while, so :meth:`synthesize` has its own ``timeout``."""

    def __init__(
        self,
        url: str,
        token: str | None = None,
        tls: str | Path | bytes | None = None,
        tls_domain: str | None = None,
        timeout: float = 10.0,
    ) -> None:
        u = urlparse(url.strip())
        if u.scheme not in ("http", "https") or not u.hostname or u.port is None:
            raise ValueError(f"url: expected http://host:port or https://host:port, got {url!r}")
        self.url = url.strip()
        self.timeout = timeout
        target = f"{u.hostname}:{u.port}" if ":" not in u.hostname else f"[{u.hostname}]:{u.port}"
        options: list[tuple[str, Any]] = [
            ("grpc.max_receive_message_length", _MAX_MESSAGE),
            ("grpc.max_send_message_length", _MAX_MESSAGE),
        ]
        if u.scheme == "https":
            ca = Path(tls).read_bytes() if isinstance(tls, (str, Path)) else tls
            if tls_domain:
                options.append(("grpc.ssl_target_name_override", tls_domain))
            self._channel = grpc.secure_channel(target, grpc.ssl_channel_credentials(root_certificates=ca), options)
        else:
            if tls is not None:
                raise ValueError("tls: a CA certificate needs an https:// url")
            self._channel = grpc.insecure_channel(target, options)
        self._metadata: tuple[tuple[str, str], ...] = (("authorization", f"Bearer {token}"),) if token else ()
        self._stub = shared_control_pb2_grpc.SharedControlStub(self._channel)

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _call(self, method: Any, request: Any, timeout: float | None = None) -> Any:
        try:
            return method(request, timeout=timeout or self.timeout, metadata=self._metadata)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None

    def _call_keyed(
        self, method: Any, request: Any, timeout: float | None, key: str | None
    ) -> tuple[Any, str | None]:
        """A unary call with the routing key ``key`` (if known) in its metadata; returns the reply and the
        ``dsas-routing-key`` the server answered with."""
        metadata = self._metadata + (((ROUTING_KEY_HEADER, key),) if key else ())
        try:
            reply, call = method.with_call(request, timeout=timeout or self.timeout, metadata=metadata)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        answered = dict(call.initial_metadata() or ()).get(ROUTING_KEY_HEADER)
        return reply, answered

    def synthesize(
        self,
        vehicle: Mapping[str, Any] | problem_pb2.VehicleParams | None = None,
        driver: Mapping[str, Any] | problem_pb2.DriverParams | None = None,
        design: Mapping[str, Any] | problem_pb2.DesignSpec | None = None,
        timeout: float = 600.0,
        routing_key: str | None = None,
    ) -> GainSet:
        """The gain set of a problem (the server's cache, or a synthesis there). Every field is optional
        (absent: the paper's value), e.g. ``synthesize(vehicle={"massKg": 1600})`` or
        ``design={"tau_1_candidates": [0.5]}`` (proto3 JSON or proto field names). ``routing_key``, when
        known (a gain set's :attr:`GainSet.routing_key`), is sent as ``dsas-routing-key``; this package
        does not derive keys itself, so a first Synthesize through a proxy is routed by the client's address
        (the replica it reaches fills the gain set from its peers or synthesises it)."""
        req = pb.SynthesizeRequest(
            vehicle=_message(problem_pb2.VehicleParams, vehicle, "vehicle"),
            driver=_message(problem_pb2.DriverParams, driver, "driver"),
            design=_message(problem_pb2.DesignSpec, design, "design"),
        )
        resp, key = self._call_keyed(self._stub.Synthesize, req, timeout, routing_key)
        if not resp.HasField("gain_set"):
            raise ProtocolError("the server's SynthesizeResponse has no gain_set")
        return GainSet.from_proto(resp.gain_set, key)

    def get_gain_set(self, id: str, routing_key: str | None = None) -> GainSet:
        """A stored gain set by its id (64 hex digits), with ``routing_key`` as ``dsas-routing-key`` when
        given."""
        g, key = self._call_keyed(self._stub.GetGainSet, pb.GetGainSetRequest(id=id), None, routing_key)
        return GainSet.from_proto(g, key)

    def list_gain_sets(self) -> list[GainSetSummary]:
        """Summaries of every stored gain set."""
        resp = self._call(self._stub.ListGainSets, pb.ListGainSetsRequest())
        return [GainSetSummary.from_proto(s) for s in resp.gain_sets]

    def assist(
        self,
        gain_set: GainSet | str,
        step_timeout: float = 1.0,
        connect_timeout: float = 2.0,
        backoff_min: float = 0.1,
        backoff_max: float = 2.0,
    ) -> Assist:
        """A Step session with ``gain_set`` (a :class:`GainSet` or its id); see :class:`dsas.Assist`. With a
        :class:`GainSet` the stream carries its routing key, and a replica that does not hold it
        (``NOT_FOUND``) is asked to ``Synthesize`` its problem before the stream is opened again."""
        return Assist(self, gain_set, step_timeout, connect_timeout, backoff_min, backoff_max)
