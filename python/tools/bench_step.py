"""Per-step cost of the three ways to reach the Step law, same machine, same run, one server:

- the Python client's ``Assist.step`` (one lockstep round trip);
- the FMU's ``fmi3DoStep`` through fmpy's ``FMU3Slave`` (one round trip inside the FMU; only the doStep
  call is timed), against the server and in the local mode;
- the Rust client: ``dsas run wind-gust --server`` (wall time per simulated step, the simulator's own
  arithmetic included).

    python tools/bench_step.py --server http://127.0.0.1:50051 --fmu ../target/fmu/dsas-assist.fmu \\
        --dsas ../target/debug/dsas [-n 5000]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import fmpy
from fmpy import read_model_description
from fmpy.fmi3 import FMU3Slave

import dsas

X = [0.05, -0.01, 0.004, 0.3, 0.002, -0.001]


def summary(name: str, s: list[float]) -> str:
    s = sorted(s)
    return f"{name}: median {statistics.median(s) * 1e6:.0f} us, p99 {s[int(0.99 * len(s))] * 1e6:.0f} us (n = {len(s)})"


def python_client(url: str, g: dsas.GainSet, n: int) -> list[float]:
    with dsas.Client(url) as c, c.assist(g, step_timeout=1.0) as a:
        out = []
        for k in range(n + 200):
            t0 = time.perf_counter()
            a.step(X, v_x=15.0, driver_torque=0.5, driver_state=1.0, t=k * 1e-3)
            out.append(time.perf_counter() - t0)
        assert a.outages == 0
    return out[200:]


def fmu_do_step(path: str, n: int, start: dict) -> list[float]:
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    with tempfile.TemporaryDirectory() as tmp:
        fmu = FMU3Slave(guid=md.guid, unzipDirectory=fmpy.extract(path, unzipdir=tmp), modelIdentifier="dsas_assist")
        fmu.instantiate()
        for k, v in start.items():
            if isinstance(v, bool):
                fmu.setBoolean([vr[k]], [v])
            elif isinstance(v, str):
                fmu.setString([vr[k]], [v])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        ins = [vr[k] for k in ("v_y", "r", "psi_l", "y_l", "delta", "delta_dot", "driver_torque")]
        out = []
        for k in range(n + 200):
            fmu.setFloat64(ins, [*X, 0.5])
            t0 = time.perf_counter()
            fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
            out.append(time.perf_counter() - t0)
            fmu.getFloat64([vr["assist_torque"]])
        assert fmu.getInt32([vr["outages"]]) == [0]
        fmu.terminate()
        fmu.freeInstance()
    return out[200:]


def rust_client(dsas_bin: str, url: str, n: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(
            [dsas_bin, "run", "wind-gust", "--server", url, "--duration", str(n / 1000), "--out", tmp]
            + ["--no-plots", "--quiet"],
            check=True,
        )
        j = json.loads((Path(tmp) / "wind-gust" / "summary.json").read_text())
    j = j.get("run", j)
    return j["wall_seconds"] / j["steps"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--server", required=True)
    ap.add_argument("--fmu", required=True)
    ap.add_argument("--dsas", required=True)
    ap.add_argument("-n", type=int, default=5000)
    a = ap.parse_args()
    with dsas.Client(a.server) as c:
        g = c.synthesize()
    with tempfile.TemporaryDirectory() as tmp:
        gfile = g.save(Path(tmp) / "g.json")
        print(summary("python Assist.step", python_client(a.server, g, a.n)))
        print(summary("FMU doStep (server)", fmu_do_step(a.fmu, a.n, {"server_url": a.server, "gain_set_id": g.id})))
        print(summary("FMU doStep (local)", fmu_do_step(a.fmu, a.n, {"local": True, "gain_set_file": str(gfile)})))
    print(f"rust dsas run --server: {rust_client(a.dsas, a.server, a.n) * 1e6:.0f} us per step (mean, n = {a.n})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
