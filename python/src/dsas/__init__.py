"""dsas: the Python client of the dsas shared-steering control service.

    import dsas
    with dsas.Client("http://127.0.0.1:50051") as c:
        g = c.synthesize()                       # the paper's controller (cached by the server)
        with c.assist(g, step_timeout=0.05) as a:
            out = a.step([0, 0, 0, 0.2, 0, 0], v_x=15.0, driver_torque=0.0, driver_state=1.0)
            print(out.torque, out.mu, out.fault_code)

The generated messages and stub are ``dsas.v1.*_pb2`` (from proto/dsas/v1/).
"""

from dsas.assist import STATE_FIELDS, Assist, FaultCode, StepOutput
from dsas.client import Client
from dsas.errors import (
    DeadlineExceeded,
    DsasError,
    FailedPrecondition,
    InvalidArgument,
    NotFound,
    ProtocolError,
    ResourceExhausted,
    Unauthenticated,
    Unavailable,
)
from dsas.gainset import GainSet, GainSetSummary

__all__ = [
    "Assist",
    "Client",
    "DeadlineExceeded",
    "DsasError",
    "FailedPrecondition",
    "FaultCode",
    "GainSet",
    "GainSetSummary",
    "InvalidArgument",
    "NotFound",
    "ProtocolError",
    "ResourceExhausted",
    "STATE_FIELDS",
    "StepOutput",
    "Unauthenticated",
    "Unavailable",
]
__version__ = "0.1.0"
