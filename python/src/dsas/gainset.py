"""Gain sets as numpy arrays (from the ``dsas.v1.GainSet`` message)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from google.protobuf import json_format

from dsas.v1 import gain_set_pb2, shared_control_pb2

__all__ = ["GainSet", "GainSetSummary", "matrix"]


def matrix(m: gain_set_pb2.Matrix) -> np.ndarray:
    """A ``dsas.v1.Matrix`` (row-major) as a ``rows x cols`` float array."""
    return np.asarray(m.data, dtype=float).reshape(m.rows, m.cols)


def _to_dict(msg: Any) -> dict[str, Any]:
    return json_format.MessageToDict(msg, always_print_fields_with_no_presence=True)


@dataclass(frozen=True)
class GainSet:
    """Everything Theorem 1 produced for one problem.

    ``gains`` are the 8 rule gains ``K_i`` (8 x 6, vertex order, original state units), ``lyapunov_p`` is
    ``P = X^-1`` (6 x 6), ``gamma`` the guaranteed L2 gain (``output_bound = sqrt(gamma)``), ``wind_bound_n``
    the wind bound the gains hold for, and ``certificate`` every decision variable of Theorem 1 as arrays.
    ``problem`` is the complete, defaulted problem (proto3 JSON names). ``proto`` is the message itself.
    ``routing_key`` is the ``dsas-routing-key`` the server answered it with (None when read from a file):
    :meth:`dsas.Client.assist` sends it on the Step stream, so that a proxy routes the stream to the replica
    that holds the gain set."""

    id: str
    gains: np.ndarray
    lyapunov_p: np.ndarray
    gamma: float
    output_bound: float
    tau1: float
    tau2: float
    wind_bound_n: float
    wind_capacity_n: float
    certificate: dict[str, np.ndarray | float]
    problem: dict[str, Any]
    premises: dict[str, float]
    verification: dict[str, Any]
    proto: gain_set_pb2.GainSet = field(repr=False, compare=False)
    routing_key: str | None = field(default=None, compare=False)

    @classmethod
    def from_proto(cls, g: gain_set_pb2.GainSet, routing_key: str | None = None) -> "GainSet":
        c = g.certificate
        cert: dict[str, np.ndarray | float] = {}
        for name in ("x", "v", "w", "x21", "x31"):
            cert[name] = matrix(getattr(c, name))
        for name in ("s", "x22", "x23", "x32", "x33"):
            cert[name] = np.asarray(getattr(c, name), dtype=float)
        cert["tau2"] = c.tau2
        cert["gamma"] = c.gamma
        return cls(
            id=g.id,
            gains=matrix(g.gains),
            lyapunov_p=matrix(g.lyapunov_p),
            gamma=g.gamma,
            output_bound=g.output_bound,
            tau1=g.tau1,
            tau2=g.tau2,
            wind_bound_n=g.wind_bound_n,
            wind_capacity_n=g.wind_capacity_n,
            certificate=cert,
            problem=_to_dict(g.problem),
            premises=_to_dict(g.premises),
            verification=_to_dict(g.verification),
            proto=g,
            routing_key=routing_key,
        )

    def to_json(self) -> str:
        """The proto3 JSON of the gain set, every field printed: the JSON of ``dsas synth --json``, which
        ``dsas run --gain-set`` and the FMU's local mode read."""
        return json.dumps(_to_dict(self.proto), indent=1)

    def save(self, path: str | Path) -> Path:
        """Write :meth:`to_json` to ``path``."""
        p = Path(path)
        p.write_text(self.to_json())
        return p

    @classmethod
    def load(cls, path: str | Path) -> "GainSet":
        """A gain set from its JSON file (``dsas synth --json`` or :meth:`save`)."""
        g = gain_set_pb2.GainSet()
        json_format.Parse(Path(path).read_text(), g)
        return cls.from_proto(g)


@dataclass(frozen=True)
class GainSetSummary:
    """One row of ``list_gain_sets``."""

    id: str
    algorithm_version: str
    gamma: float
    output_bound: float
    tau1: float
    wind_bound_n: float
    wind_bound_source: str
    wind_capacity_n: float
    speed_min_mps: float
    speed_max_mps: float
    payload_bytes: int

    @classmethod
    def from_proto(cls, s: shared_control_pb2.GainSetSummary) -> "GainSetSummary":
        return cls(
            id=s.id,
            algorithm_version=s.algorithm_version,
            gamma=s.gamma,
            output_bound=s.output_bound,
            tau1=s.tau1,
            wind_bound_n=s.wind_bound_n,
            wind_bound_source=s.wind_bound_source,
            wind_capacity_n=s.wind_capacity_n,
            speed_min_mps=s.speed_min_mps,
            speed_max_mps=s.speed_max_mps,
            payload_bytes=s.payload_bytes,
        )
