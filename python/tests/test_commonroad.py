"""The CommonRoad example (examples/commonroad_wind_gust.py) against `dsas run wind-gust --linear-driver`,
the same gain set through the same server, the same driver model (6) and the same 1 kHz Step loop; only
the vehicle differs (CommonRoad's single-track model with one fitted tyre coefficient against the Rust
simulator's plant). See TOLERANCES for what that difference allows."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("vehiclemodels")

import dsas  # noqa: E402
from conftest import REPO, Server, binary  # noqa: E402

sys.path.insert(0, str(REPO / "python" / "examples"))
import commonroad_wind_gust as example  # noqa: E402

#: Relative tolerances of the comparison, from the model difference (see the README's Python section):
#: CommonRoad's single-track car is neutral-steering by construction (one cornering coefficient for both
#: axles, fitted to Table 1's C_f + C_r), the Rust plant under-steers (Table 1's own C_f, C_r) with its
#: tyre model. Measured: see the README.
TOLERANCES = {"peak_offset": 0.25, "peak_torque": 0.25, "peak_time_s": 1.0}


def metrics(t: np.ndarray, y: np.ndarray, torque: np.ndarray) -> dict[str, float]:
    w = (t >= 70.0) & (t < 90.0)
    i = int(np.argmax(np.abs(y[w])))
    return {
        "peak_offset": float(np.abs(y[w]).max()),
        "peak_time_s": float(t[w][i]),
        "peak_torque": float(np.abs(torque[w]).max()),
    }


def test_the_commonroad_car_through_a_step_at_1_khz_matches_dsas_run(
    server: Server, client: dsas.Client, gain_set: dsas.GainSet, tmp_path: Path
) -> None:
    subprocess.run(
        [str(binary("DSAS_BIN", "dsas")), "run", "wind-gust", "--linear-driver", "--server", server.url]
        + ["--out", str(tmp_path), "--no-plots", "--quiet", "--trace-every", "10"],
        check=True,
        timeout=240,
    )
    with open(tmp_path / "wind-gust" / "trace.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    rust_t = np.array([float(r["t"]) for r in rows])
    rust = metrics(rust_t, np.array([float(r["offset"]) for r in rows]), np.array([float(r["assist_torque"]) for r in rows]))
    rest = rust_t < 60.0
    assert np.abs(np.array([float(r["offset"]) for r in rows])[rest]).max() < 1e-9, "at rest before 60 s"

    with client.assist(gain_set, step_timeout=1.0) as a:
        r = example.simulate(a, gain_set.problem["driver"])
    assert r.outages == 0 and r.faults == 0
    py = metrics(np.array(r.t), np.array(r.y), np.array(r.assist_torque))
    print(f"dsas run: {rust}\nCommonRoad: {py}")
    for k in ("peak_offset", "peak_torque"):
        assert abs(py[k] - rust[k]) <= TOLERANCES[k] * rust[k], (k, py[k], rust[k])
    assert abs(py["peak_time_s"] - rust["peak_time_s"]) <= TOLERANCES["peak_time_s"]
