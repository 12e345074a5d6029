"""Checks a run's MDF 4 export against its recording, each read by a reader
that knows nothing of skyloop: the MDF file with asammdf, the MCAP file with the
`mcap` package (and its protobuf decoder for the default encoding).

    python3 mdf4_check.py RUN.mcap EXPORT.mf4 TESTS_DIR

Every topic must be one channel group named after it, with a master channel
`time_s` (s) equal to the messages' times, and every numeric field a channel
of the SI unit its name ends in, equal to the recorded value (a per-corner
array one channel per corner, a boolean 0 or 1, a missing value NaN). Each
`/can/signals/MESSAGE` topic (a bus decoded with its DBC) must be a group too,
timed by the messages' log times, a channel per property of its JSON Schema in
the unit its description gives. Prints one JSON line of what was compared;
exits 1 naming the first difference."""

import json
import math
import sys

sys.path.insert(0, sys.argv[3])

from asammdf import MDF
from mcap.reader import make_reader
from mcap_rows import rows

TOPICS = ["/plant/state", "/plant/sensors", "/controller/command", "/timing", "/plant/take_up"]
CORNERS = ["fl", "fr", "rl", "rr"]
# The unit of a name's last token, as the project's names state them.
UNITS = {"mps2": "m/s^2", "radps2": "rad/s^2", "radps": "rad/s", "mps": "m/s", "rad": "rad",
         "m": "m", "n": "N", "a": "A", "s": "s", "us": "us", "ns": "ns"}


def unit(name):
    return UNITS.get(name.rsplit("_", 1)[-1], "") if "_" in name else ""


def recorded(path):
    """{topic: [fields]} of the recording, in SI whichever its encoding, and
    {bus topic: {signal: unit}} from the schemas of its decoded messages."""
    out = {t: [] for t in TOPICS}
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    json_topics = {c.topic for c in summary.channels.values() if c.message_encoding == "json"}
    units = {}
    for c in summary.channels.values():
        if c.topic.startswith("/can/signals/"):
            props = json.loads(summary.schemas[c.schema_id].data)["properties"]
            units[c.topic] = {k: (p["description"] if p["type"] == "number" else "") for k, p in props.items()}
            out[c.topic] = []
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=sorted(json_topics & set(out))):
            fields = json.loads(message.data)
            if channel.topic in units:
                fields["time_s"] = message.log_time / 1e9
            out[channel.topic].append(fields)
    proto = [t for t in TOPICS if t not in json_topics]
    if proto:
        for _, topic, r in rows(path, proto):
            out[topic].append(r)
    return out, units


def channels_of(fields):
    """(channel name, value) of each field of one message, the master apart."""
    for k, v in fields.items():
        if k == "time_s" or isinstance(v, str):
            continue
        if isinstance(v, list):
            for i, x in enumerate(v):
                tag = CORNERS[i] if len(v) == 4 else str(i)
                stem, _, token = k.rpartition("_")
                yield (f"{stem}_{tag}_{token}" if unit(k) else f"{k}_{tag}"), x
        else:
            yield k, v


def as_float(v):
    if v is None:
        return math.nan
    return float(v)


def same(a, b):
    return (math.isnan(a) and math.isnan(b)) or a == b


def fail(why):
    print(why, file=sys.stderr)
    sys.exit(1)


def main():
    mcap_path, mdf_path = sys.argv[1], sys.argv[2]
    want, bus_units = recorded(mcap_path)
    mdf = MDF(mdf_path)
    groups = {g.channel_group.acq_name: i for i, g in enumerate(mdf.groups)}
    compared = {"groups": 0, "channels": 0, "values": 0, "units": {}}
    if sorted(groups) != sorted(t for t, m in want.items() if m):
        fail(f"groups {sorted(groups)}, the recording's topics with messages {sorted(t for t, m in want.items() if m)}")
    for topic, msgs in want.items():
        if not msgs:
            continue
        if topic not in groups:
            fail(f"{topic}: no channel group of that name in {sorted(groups)}")
        g = groups[topic]
        names = [c.name for c in mdf.groups[g].channels]
        master = mdf.groups[g].channels[0]
        if master.name != "time_s" or master.unit != "s":
            fail(f"{topic}: master channel {master.name!r} in {master.unit!r}, not time_s in s")
        expected = {}
        if topic in bus_units:
            # A decoded message: every signal of the schema, NaN where a frame has none.
            for m in msgs:
                for name in bus_units[topic]:
                    expected.setdefault(name, []).append(as_float(m.get(name)))
        else:
            for m in msgs:
                for name, v in channels_of(m):
                    expected.setdefault(name, []).append(as_float(v))
        unit_of = (lambda n: bus_units[topic][n]) if topic in bus_units else unit
        if sorted(expected) != sorted(n for n in names if n != "time_s"):
            fail(f"{topic}: channels {sorted(names)}, the recording's fields give {sorted(expected)}")
        for name, values in expected.items():
            s = mdf.get(name, group=g)
            if s.unit != unit_of(name):
                fail(f"{topic} {name}: unit {s.unit!r}, not {unit_of(name)!r}")
            if len(s.samples) != len(values):
                fail(f"{topic} {name}: {len(s.samples)} samples, {len(values)} messages")
            for i, (got, exp) in enumerate(zip(s.samples, values)):
                if not same(float(got), exp):
                    fail(f"{topic} {name} sample {i}: {got!r} in the MDF file, {exp!r} recorded")
            times = [m["time_s"] for m in msgs]
            for i, (got, exp) in enumerate(zip(s.timestamps, times)):
                if float(got) != exp:
                    fail(f"{topic} {name} time {i}: {got!r} in the MDF file, {exp!r} recorded")
            compared["channels"] += 1
            compared["values"] += len(values)
            if s.unit:
                compared["units"][s.unit] = compared["units"].get(s.unit, 0) + 1
        compared["groups"] += 1
    print(json.dumps(compared))


main()
