"""The committed stubs (src/dsas/v1/) are what grpcio-tools generates from proto/ now."""

import importlib.util
import sys
from pathlib import Path

import pytest

TOOLS = Path(__file__).resolve().parents[1] / "tools"


@pytest.mark.skipif(importlib.util.find_spec("grpc_tools") is None, reason="needs grpcio-tools")
def test_committed_stubs_are_fresh() -> None:
    sys.path.insert(0, str(TOOLS))
    try:
        import gen_stubs
    finally:
        sys.path.remove(str(TOOLS))
    assert gen_stubs.stale() == [], "run: python python/tools/gen_stubs.py"
