"""A third-party XCP master (pyxcp) against skyloop's slave, and the check of
what it saw against the run's MCAP.

    python3 xcp_client.py talk HOST PORT OUT.json DAQ_SECONDS
        connects (retrying while the run starts), reads GET_ID (the A2L's name
        and the A2L itself), finds every address in that A2L, SHORT_UPLOADs the
        plant's cycle with a measurement, DOWNLOADs a new sky-hook gain and
        reads it back, tries an out-of-range gain, runs a DAQ list on the 1 ms
        event for DAQ_SECONDS, disconnects, reconnects and uploads again.
    python3 xcp_client.py check OUT.json RUN_DIR
        compares what the master saw with RUN_DIR/run.mcap and prints one JSON
        line of figures; exits 1 naming the first disagreement.
"""

import json
import re
import struct
import sys
import time


def a2l_addresses(text):
    """Every MEASUREMENT's and CHARACTERISTIC's address, from the A2L alone."""
    out = {}
    for kind in ("MEASUREMENT", "CHARACTERISTIC"):
        for m in re.finditer(r"/begin\s+%s\s+(\S+)(.*?)/end\s+%s" % (kind, kind), text, re.S):
            name, body = m.group(1), m.group(2)
            if kind == "MEASUREMENT":
                a = re.search(r"ECU_ADDRESS\s+(0x[0-9A-Fa-f]+|\d+)", body)
            else:
                a = re.search(r"^\s*\"[^\"]*\"\s+VALUE\s+(0x[0-9A-Fa-f]+|\d+)", body, re.S)
            if a:
                out[name] = int(a.group(1), 0)
    return out


def talk(host, port, out_path, daq_seconds):
    from pyxcp import Master
    from pyxcp.config import create_application_from_config, set_application
    from pyxcp.daq_stim import DaqList, DaqOnlinePolicy
    from pyxcp.types import XcpResponseError

    class Collect(DaqOnlinePolicy):
        def __init__(self, lists):
            super().__init__(lists)
            self.samples = []

        def initialize(self):
            pass

        def finalize(self):
            pass

        def on_daq_list(self, daq_list, ts0, ts1, payload):
            self.samples.append((daq_list, ts0, ts1, list(payload)))

    app = create_application_from_config({"Transport": {"Eth": {"host": host, "port": port, "protocol": "UDP"}, "timeout": 2.0}, "General": {"disable_error_handling": True}})
    set_application(app)
    got = {"errors": []}

    def connect(master):
        deadline = time.time() + 60
        while True:
            try:
                return master.connect()
            except Exception as e:  # the run may not be up yet
                if time.time() > deadline:
                    raise
                time.sleep(0.2)

    measure = None
    with Master("eth", config=app, policy=None) as x:
        connect(x)
        got["a2l_name"] = x.identifier(1)
        a2l = x.identifier(4)
        got["a2l_bytes"] = len(a2l)
        addr = a2l_addresses(a2l)
        got["addresses"] = len(addr)
        cycle_at, heave_at = addr["plant_state.cycle"], addr["plant_state.heave_m"]
        assert heave_at - cycle_at == 16, "cycle, time_s, heave_m lie together"
        # The slave is up before the loop: wait for the first cycle stored.
        while struct.unpack("<Q", x.shortUpload(8, cycle_at, 0))[0] == 0:
            time.sleep(0.01)
        uploads = []
        for _ in range(5):
            raw = x.shortUpload(24, cycle_at, 0)
            cycle, time_s, heave = struct.unpack("<Qdd", raw)
            uploads.append([cycle, time_s, heave])
            time.sleep(0.05)
        got["uploads"] = uploads
        gain_at = addr["skyhook.c_sky_ns_per_m"]
        old = struct.unpack("<d", x.shortUpload(8, gain_at, 0))[0]
        new = old * 2.0
        x.setMta(gain_at, 0)
        x.download(struct.pack("<d", new))
        got["gain"] = {"old": old, "new": new, "read_back": struct.unpack("<d", x.shortUpload(8, gain_at, 0))[0]}
        try:
            x.setMta(gain_at, 0)
            x.download(struct.pack("<d", -1.0))
            got["out_of_range"] = "accepted"
        except XcpResponseError as e:
            got["out_of_range"] = str(e)
        got["gain_after_refusal"] = struct.unpack("<d", x.shortUpload(8, gain_at, 0))[0]
        try:
            x.buildChecksum(16)  # not served by skyloop's slave
            got["unknown"] = "answered"
        except XcpResponseError as e:
            got["unknown"] = str(e)
        x.disconnect()

    # The DAQ list: the plant's cycle and three signals on event 0 (every plant cycle).
    signals = ["plant_state.cycle", "plant_state.heave_m", "command.current_cmd_fl_a", "timing.wake_latency_us"]
    types = ["U64", "F64", "F64", "F64"]
    lists = [DaqList(name="plant", event_num=0, stim=False, enable_timestamps=True, measurements=[(s, addr[s], 0, t) for s, t in zip(signals, types)], priority=0, prescaler=1)]
    policy = Collect(lists)
    with Master("eth", config=app, policy=policy) as x:
        connect(x)
        if x.slaveProperties.optionalCommMode:
            x.getCommModeInfo()
        got["status_before"] = str(x.getStatus().sessionStatus)
        policy.setup()
        started = time.time()
        policy.start()
        time.sleep(daq_seconds)
        policy.stop()
        stopped = time.time()
        # Reconnect: a new session on the same slave.
        x.disconnect()
        connect(x)
        raw = x.shortUpload(24, cycle_at, 0)
        got["after_reconnect"] = list(struct.unpack("<Qdd", raw))
        x.disconnect()
    got["daq"] = {"seconds": stopped - started, "signals": signals, "samples": [[s[2]] + s[3] for s in policy.samples if s[0] == 0]}
    with open(out_path, "w") as f:
        json.dump(got, f)


def check(out_path, run_dir):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    got = json.load(open(out_path))
    state, command, timing, calibration = {}, {}, {}, []
    with open(f"{run_dir}/run.mcap", "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(topics=["/calibration"]):
            calibration.append(json.loads(message.data))
        f.seek(0)
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, m in reader.iter_decoded_messages(topics=["/plant/state", "/controller/command", "/timing"]):
            table = {"/plant/state": state, "/controller/command": command, "/timing": timing}[channel.topic]
            table[m.cycle] = (message.log_time, message.publish_time, m)

    def fail(why):
        print(json.dumps({"failed": why}))
        sys.exit(1)

    def near(x, recorded, per_si):
        # The protobuf topics hold integers of a finer unit, rounded: the nearest one to the value.
        return abs(x * per_si - recorded) <= 0.5 + 1e-6

    for cycle, time_s, heave in got["uploads"] + [got["after_reconnect"]]:
        if cycle not in state:
            fail(f"uploaded cycle {cycle} is not in the MCAP")
        log_time, _, s = state[cycle]
        if abs(time_s * 1e9 - log_time) > 1 or not near(heave, s.heave_um, 1e6):
            fail(f"cycle {cycle}: upload {time_s} s {heave} m, MCAP {log_time} ns {s.heave_um} um")
    samples = got["daq"]["samples"]
    if not samples:
        fail("no DAQ samples")
    cycles = [s[1] for s in samples]
    gaps = sum(b - a - 1 for a, b in zip(cycles, cycles[1:]))
    if any(b <= a for a, b in zip(cycles, cycles[1:])):
        fail("DAQ cycles are not strictly increasing")
    t0, c0 = samples[0][0], samples[0][1]
    for ts, cycle, heave, current, wake in samples:
        if cycle not in state:
            fail(f"DAQ cycle {cycle} is not in the MCAP")
        s, c, t = state[cycle][2], command[cycle][2], timing[cycle][2]
        if not (near(heave, s.heave_um, 1e6) and near(current, c.current_cmd_ua[0], 1e6) and near(wake, t.wake_latency_ns, 1e3)):
            fail(f"DAQ cycle {cycle}: {heave} {current} {wake} against MCAP {s.heave_um} {c.current_cmd_ua[0]} {t.wake_latency_ns}")
        # pyxcp counts the slave's timestamps (simulated time, 1 us ticks) from the first, in ns.
        if ts - t0 != (state[cycle][0] - state[c0][0]):
            fail(f"DAQ cycle {cycle}: timestamp {ts - t0} ns after the first, simulated {state[cycle][0] - state[c0][0]} ns")
    # The plant's own pace over the DAQ window: the recorded wake-ups of its first and last cycles.
    plant_s = (state[cycles[-1]][1] - state[cycles[0]][1]) * 1e-9
    print(json.dumps({
        "uploads": len(got["uploads"]) + 1,
        "daq_samples": len(samples),
        "daq_rate_hz": len(samples) / got["daq"]["seconds"],
        "daq_gaps": gaps,
        "daq_per_plant_s": (len(samples) - 1) / plant_s if plant_s > 0 else None,
        "plant_cycles_per_s": (cycles[-1] - cycles[0]) / plant_s if plant_s > 0 else None,
        "daq_first_cycle": samples[0][1] if samples else None,
        "daq_last_cycle": samples[-1][1] if samples else None,
        "calibration": calibration,
        "gain": got["gain"],
        "gain_after_refusal": got["gain_after_refusal"],
        "out_of_range": got["out_of_range"],
        "unknown": got["unknown"],
        "a2l_name": got["a2l_name"],
        "a2l_bytes": got["a2l_bytes"],
        "addresses": got["addresses"],
    }))


if __name__ == "__main__":
    if sys.argv[1] == "talk":
        talk(sys.argv[2], int(sys.argv[3]), sys.argv[4], float(sys.argv[5]))
    else:
        check(sys.argv[2], sys.argv[3])
