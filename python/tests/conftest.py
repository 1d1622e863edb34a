"""Fixtures: the real dsas-server binary on 127.0.0.1:0 (a temporary store, metrics off), and clients.

The binary is ``$DSAS_SERVER_BIN`` if set, else ``target/debug/dsas-server`` of this repository (``make
python-test`` builds it); ``dsas`` likewise (``$DSAS_BIN``, else ``target/debug/dsas``)."""

from __future__ import annotations

import os
import queue
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

import dsas

REPO = Path(__file__).resolve().parents[2]
LISTENING = "dsas-server listening on"


def binary(env: str, name: str) -> Path:
    p = Path(os.environ.get(env) or REPO / "target" / "debug" / name)
    if not p.is_file():
        pytest.fail(f"{p} not found: cargo build -p dsas-server -p dsas-client (or set {env})")
    return p


class Server:
    """One dsas-server child process; ``url`` is where it listens."""

    def __init__(self, store: Path, *args: str) -> None:
        cmd = [str(binary("DSAS_SERVER_BIN", "dsas-server")), "--listen", "127.0.0.1:0", "--store", str(store)]
        cmd += ["--metrics-listen", "off", *args]
        env = {**os.environ, "RUST_LOG": os.environ.get("RUST_LOG", "warn")}
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env)
        lines: queue.SimpleQueue[str] = queue.SimpleQueue()
        threading.Thread(target=lambda: [lines.put(x) for x in self.proc.stdout], daemon=True).start()
        try:
            while True:
                line = lines.get(timeout=30)
                if line.startswith(LISTENING):
                    self.addr = line[len(LISTENING) :].strip()
                    break
        except queue.Empty:
            self.stop()
            pytest.fail("dsas-server did not announce its address within 30 s")
        self.url = f"http://{self.addr}"

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    s = Server(tmp_path_factory.mktemp("store"))
    yield s
    s.stop()


@pytest.fixture(scope="session")
def client(server: Server) -> Iterator[dsas.Client]:
    with dsas.Client(server.url) as c:
        yield c


@pytest.fixture(scope="session")
def gain_set(client: dsas.Client) -> dsas.GainSet:
    """The paper's controller (one synthesis per test session)."""
    return client.synthesize()
