"""The CommonRoad example (examples/commonroad_wind_gust.py) against `dsas run wind-gust --linear-driver`,
the same gain set through the same server, the same driver model (6) and the same 1 kHz Step loop; only
the vehicle differs (CommonRoad's single-track model with one fitted tyre coefficient against the Rust
simulator's plant). TOLERANCES says what that difference allows and why."""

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

#: The tolerances the model difference allows. Both loops run the same gain set, driver (6), column (3),
#: wind step and 1 kHz zero-order hold; the cars differ. CommonRoad's single-track car has one normalised
#: cornering coefficient for both axles (fitted to Table 1's C_f + C_r: front 122.9, rear 84.6 kN/rad, a
#: neutral-steering car), the Rust plant has Table 1's 94.3 and 113.3 kN/rad (an under-steering car) and
#: its own tyre model. Measured (README, Python section): the assistance torque peaks within 5 % of each
#: other and the offset peaks at the same time (the gust's end, 76 s), but the neutral-steering car drifts
#: less under the side force: a peak offset of 0.30 against 0.46 m. So: the torque within 15 %, the time
#: of the peak within 0.1 s, the peak offset within a factor 2 (the stiffness split, not the controller).
TOLERANCES = {"peak_torque": 0.15, "peak_time_s": 0.1, "peak_offset_ratio": 2.0}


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
    assert abs(py["peak_torque"] - rust["peak_torque"]) <= TOLERANCES["peak_torque"] * rust["peak_torque"]
    ratio = TOLERANCES["peak_offset_ratio"]
    assert rust["peak_offset"] / ratio <= py["peak_offset"] <= rust["peak_offset"] * ratio
    assert abs(py["peak_time_s"] - rust["peak_time_s"]) <= TOLERANCES["peak_time_s"]
