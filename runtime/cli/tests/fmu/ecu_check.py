"""Checks a run of Ecu.py's FMU against its law, computed here again from the
recording alone (the Python mcap reader): every command the plant took up
must be the law of the sensor frame it answers, with each invalid channel
replaced by its last valid value, or the fail-safe's passive current.

Usage: ecu_check.py RUN.mcap GAIN PASSIVE_A TESTS_DIR; prints one JSON line."""

import json
import math
import sys

sys.path.insert(0, sys.argv[4])
from mcap_rows import rows  # noqa: E402

CHANNELS = ["accel_fl_mps2", "accel_fr_mps2", "accel_rl_mps2", "accel_rr_mps2", "roll_rate_radps"]
# Bit of each channel in the frame's `valid`, in skyloop's channel order.
BIT = {"accel_fl_mps2": 0, "accel_fr_mps2": 1, "accel_rl_mps2": 2, "accel_rr_mps2": 3, "roll_rate_radps": 4}


def clip(a):
    return min(2.5, max(0.0, a))


def law(v, valid, gain):
    p = 3.0 * v["roll_rate_radps"]
    return [
        clip(1.2 + gain * v["accel_fl_mps2"] + p),
        clip(1.2 + gain * v["accel_fr_mps2"] - p),
        clip(1.2 + gain * v["accel_rl_mps2"] + 0.5 * v["accel_rr_mps2"]),
        clip(1.2 + gain * v["accel_rr_mps2"]) if valid else 0.1,
    ]


def main():
    path, gain, passive = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    frames, take_ups = {}, []
    for _, topic, r in rows(path, ["/plant/sensors", "/plant/take_up"]):
        if topic == "/plant/sensors":
            frames[r["cycle"]] = r
        else:
            take_ups.append(r)
    last = {c: 0.0 for c in CHANNELS}
    held = {}
    for k in sorted(frames):
        f = frames[k]
        ok = True
        for c in CHANNELS:
            if f["valid"] >> BIT[c] & 1 and math.isfinite(f[c]):
                last[c] = f[c]
            else:
                ok = False
        held[k] = (dict(last), ok)
    worst, checked, failsafe, invalid = 0.0, 0, 0, 0
    for t in take_ups:
        values, ok = held[t["answers_cycle"]]
        want = [passive] * 4 if t["controller_failsafe"] else law(values, ok, gain)
        failsafe += t["controller_failsafe"] != 0
        invalid += not ok and not t["controller_failsafe"]
        worst = max(worst, max(abs(a - b) for a, b in zip(t["current_cmd_a"], want)))
        checked += 1
    print(json.dumps({"checked": checked, "worst_a": worst, "failsafe": failsafe, "invalid": invalid}))


main()
