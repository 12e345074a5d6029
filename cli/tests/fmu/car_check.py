"""Checks skyloop's exported car with FMPy, a third-party importer: validates
it, reads its units, and simulates it under constant currents (the passive
current in the first step, as skyloop's loop applies a command from the step
after it), then compares heave acceleration and roll with `skyloop simulate`'s
trace of the same schedule.

Usage: car_check.py CAR.fmu TRACE.csv DURATION_S CURRENTS_A...; prints one JSON line."""

import csv
import json
import sys

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

fmu, trace, duration_s = sys.argv[1], sys.argv[2], float(sys.argv[3])
currents = [float(a) for a in sys.argv[4:8]]
problems = validate_fmu(fmu)
md = read_model_description(fmu)
units = {v.name: v.unit for v in md.modelVariables}
names = ["current_fl_a", "current_fr_a", "current_rl_a", "current_rr_a"]
signal = np.array(
    [(0.0, 0.3, 0.3, 0.3, 0.3), (0.001, *currents), (duration_s + 1.0, *currents)],
    dtype=[("time", np.float64)] + [(n, np.float64) for n in names],
)
result = simulate_fmu(fmu, stop_time=duration_s, output_interval=0.001, input=signal, output=["heave_accel_mps2", "roll_rad"])
with open(trace) as f:
    rows = list(csv.DictReader(f))
worst = {}
for name in ["heave_accel_mps2", "roll_rad"]:
    # FMPy's row k+1 is after k+1 steps; the trace's row k is after step k (time (k+1) ms).
    fmpy_values = result[name][1 : len(rows) + 1]
    ours = np.array([float(r[name]) for r in rows[: len(fmpy_values)]])
    scale = max(np.max(np.abs(ours)), 1e-300)
    worst[name] = float(np.max(np.abs(fmpy_values - ours)) / scale)
print(json.dumps({"problems": problems, "rows": len(rows), "compared": int(len(result) - 1), "relative": worst, "units": {k: units[k] for k in ["heave_accel_mps2", "roll_rad", "current_fl_a", "tyre_force_fl_n"]}}))
