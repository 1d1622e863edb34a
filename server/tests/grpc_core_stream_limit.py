"""Issue 11 item 8 with a gRPC C-core client (Python grpcio): past --max-step-streams, a Step stream
that has already sent its first message must get RESOURCE_EXHAUSTED, not INTERNAL "Internal error
from Core".

Usage: python grpc_core_stream_limit.py HOST:PORT ATTEMPTS
The server must run with --max-step-streams 1. Prints one line `codes: NAME=COUNT ...` and exits 0
when every refused attempt got RESOURCE_EXHAUSTED, 1 otherwise. No generated code: the messages are
written by hand (StepRequest field 1, gain_set_id; field 2, seq).
"""

import collections
import queue
import sys

import grpc

METHOD = "/dsas.v1.SharedControl/Step"
UNKNOWN_ID = "00" * 31 + "ff"


def step_request(seq: int) -> bytes:
    gid = UNKNOWN_ID.encode()
    return bytes([0x0A, len(gid)]) + gid + bytes([0x10, seq & 0x7F])


def main() -> int:
    addr, attempts = sys.argv[1], int(sys.argv[2])
    channel = grpc.insecure_channel(addr)
    grpc.channel_ready_future(channel).result(timeout=20)
    step = channel.stream_stream(
        METHOD, request_serializer=None, response_deserializer=None
    )
    # Hold the only slot: a stream that sends nothing.
    held_q: "queue.Queue[bytes]" = queue.Queue()
    held = step(iter(held_q.get, None))
    codes = collections.Counter()
    for i in range(attempts):
        q: "queue.Queue" = queue.Queue()
        q.put(step_request(i + 1))
        call = step(iter(q.get, None), timeout=10)
        try:
            for _ in call:
                codes["OK(answered)"] += 1
                break
            codes["OK(ended)"] += 1
        except grpc.RpcError as e:
            name = e.code().name
            if e.code() != grpc.StatusCode.RESOURCE_EXHAUSTED:
                name += f"({e.details()})"
            codes[name] += 1
        q.put(None)
    held_q.put(None)
    held.cancel()
    print("codes: " + " ".join(f"{k}={v}" for k, v in sorted(codes.items())))
    return 0 if codes == {"RESOURCE_EXHAUSTED": attempts} else 1


if __name__ == "__main__":
    sys.exit(main())
