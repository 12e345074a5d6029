"""Checks a run of Ecu.py's FMU against its law, computed here again from the
recording alone (the Python mcap reader): every command the plant took up
must be the law of the sensor frame it answers, with each invalid channel
replaced by its last valid value, or the fail-safe's passive current.

In real time the controller may not see every frame (an overrun skips
periods, and while the fail-safe holds the law gets no frame), so the last
valid value it held is that of a frame between the last one it is known to
have taken valid (one a taken-up command of the law answers) and the one it
answers. Each such candidate is tried; the closest counts, and
how many commands held an older frame's value is reported.

Usage: ecu_check.py RUN.mcap GAIN PASSIVE_A TESTS_DIR; prints one JSON line."""

import itertools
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


def is_valid(f, c):
    return f["valid"] >> BIT[c] & 1 and math.isfinite(f[c])


def main():
    path, gain, passive = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    frames, take_ups = {}, []
    for _, topic, r in rows(path, ["/plant/sensors", "/plant/take_up"]):
        if topic == "/plant/sensors":
            frames[r["cycle"]] = r
        else:
            take_ups.append(r)
    order = sorted(frames)
    # Frames the law surely took its values from: those a taken-up command of
    # the law answers (while the fail-safe holds, the law steps on what it held).
    seen = sorted({t["answers_cycle"] for t in take_ups if not t["controller_failsafe"]})

    def candidates(c, k):
        """The values of channel c the controller may hold when it answers frame k."""
        if is_valid(frames[k], c):
            return [frames[k][c]]
        known = [j for j in seen if j < k and is_valid(frames[j], c)]
        start = known[-1] if known else None
        values = [] if known else [0.0]
        values += [frames[j][c] for j in order if j < k and (start is None or j >= start) and is_valid(frames[j], c)]
        return list(dict.fromkeys(reversed(values)))  # the newest first

    worst, checked, failsafe, invalid, older, invalid_failsafe = 0.0, 0, 0, 0, 0, 0
    for t in take_ups:
        k = t["answers_cycle"]
        ok = all(is_valid(frames[k], c) for c in CHANNELS)
        if t["controller_failsafe"]:
            best, index = max(abs(a - passive) for a in t["current_cmd_a"]), 0
        else:
            options = itertools.product(*(candidates(c, k) for c in CHANNELS))
            errors = [max(abs(a - b) for a, b in zip(t["current_cmd_a"], law(dict(zip(CHANNELS, v)), ok, gain))) for v in options]
            index = min(range(len(errors)), key=errors.__getitem__)
            best = errors[index]
        failsafe += t["controller_failsafe"] != 0
        invalid += not ok and not t["controller_failsafe"]
        invalid_failsafe += not ok and t["controller_failsafe"] != 0
        older += index != 0
        worst = max(worst, best)
        checked += 1
    print(json.dumps({"checked": checked, "worst_a": worst, "failsafe": failsafe, "invalid": invalid, "older": older, "invalid_failsafe": invalid_failsafe}))


main()
