"""Errors of the dsas client: every failed RPC is a :class:`DsasError` carrying the gRPC code and, for an
``INVALID_ARGUMENT``, the field the server names (its ``dsas-field`` trailing metadata)."""

from __future__ import annotations

import grpc

__all__ = [
    "DsasError",
    "InvalidArgument",
    "NotFound",
    "FailedPrecondition",
    "Unauthenticated",
    "Unavailable",
    "ResourceExhausted",
    "DeadlineExceeded",
    "ProtocolError",
    "from_rpc_error",
]


class DsasError(Exception):
    """A failed call. ``code`` is the ``grpc.StatusCode`` (None for a client-side protocol error),
    ``field`` the request field the server named (or None), ``details`` the server's message and
    ``metadata`` its trailing metadata as a dict."""

    def __init__(
        self,
        message: str,
        code: grpc.StatusCode | None = None,
        field: str | None = None,
        metadata: dict[str, str] | None = None,
    ) -> None:
        super().__init__(message)
        self.code = code
        self.field = field
        self.details = message
        self.metadata = metadata or {}

    def __str__(self) -> str:
        code = self.code.name if self.code is not None else "CLIENT"
        return f"{code}: {self.details}"


class InvalidArgument(DsasError):
    """``INVALID_ARGUMENT``: ``field`` names the bad request field (e.g. ``vehicle.mass_kg``)."""


class NotFound(DsasError):
    """``NOT_FOUND``: an unknown gain-set id."""


class FailedPrecondition(DsasError):
    """``FAILED_PRECONDITION``: an infeasible or unverified design. For an infeasible one,
    ``max_wind_bound_n`` is the largest admissible wind bound the server reported."""

    @property
    def max_wind_bound_n(self) -> float | None:
        v = self.metadata.get("dsas-max-wind-bound-n")
        return float(v) if v is not None else None


class Unauthenticated(DsasError):
    """``UNAUTHENTICATED``: a missing or wrong bearer token."""


class Unavailable(DsasError):
    """``UNAVAILABLE``: the server cannot be reached, or is starting or shutting down."""


class ResourceExhausted(DsasError):
    """``RESOURCE_EXHAUSTED``: a server limit bit."""


class DeadlineExceeded(DsasError):
    """``DEADLINE_EXCEEDED``: the call's timeout passed."""


class ProtocolError(DsasError):
    """The server answered something this client cannot use."""


_BY_CODE: dict[grpc.StatusCode, type[DsasError]] = {
    grpc.StatusCode.INVALID_ARGUMENT: InvalidArgument,
    grpc.StatusCode.NOT_FOUND: NotFound,
    grpc.StatusCode.FAILED_PRECONDITION: FailedPrecondition,
    grpc.StatusCode.UNAUTHENTICATED: Unauthenticated,
    grpc.StatusCode.UNAVAILABLE: Unavailable,
    grpc.StatusCode.RESOURCE_EXHAUSTED: ResourceExhausted,
    grpc.StatusCode.DEADLINE_EXCEEDED: DeadlineExceeded,
}


def from_rpc_error(e: grpc.RpcError) -> DsasError:
    """The :class:`DsasError` of a failed call (its code, details and trailing metadata)."""
    code = e.code() if hasattr(e, "code") else grpc.StatusCode.UNKNOWN
    details = (e.details() if hasattr(e, "details") else None) or str(e)
    md: dict[str, str] = {}
    trailing = e.trailing_metadata() if hasattr(e, "trailing_metadata") else None
    for k, v in trailing or ():
        md[k] = v if isinstance(v, str) else v.decode("utf-8", "replace")
    cls = _BY_CODE.get(code, DsasError)
    return cls(details, code=code, field=md.get("dsas-field"), metadata=md)
