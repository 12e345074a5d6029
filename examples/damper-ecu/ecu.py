#!/usr/bin/env python3
"""Damper control unit (node DCU of damper_ecu.dbc) on SocketCAN.

    python3 ecu.py --iface vcan0 --dbc damper_ecu.dbc [--report out.json] [--max-s N]

The DCU receives BodyAcc, BodyRates, SuspDefl, VehicleSpeed and Ignition,
checks their E2E protection, and answers every good BodyAcc with one DamperCmd
(and every 10th with a DcuStatus as well). Its output depends only on the
sequence of frames it receives, never on when they arrive.

Sign conventions (those of skyloop's plant):
  * AccZ_xx: vertical body acceleration at the corner, upward positive, gravity
    excluded (0 at rest).
  * Defl_xx: suspension deflection, compression positive: it grows when body
    and wheel come together, so its rate is v_wheel - v_body.

Control law (on-off sky-hook, per corner, one step per good BodyAcc):
  * v_body = leaky integral of AccZ: v += DT * (a - v / TAU), DT = 10 ms,
    TAU = 1 s.
  * compression rate = finite difference of the latest two SuspDefl values
    (mm -> m) over their own 20 ms period; v_rel = v_body - v_wheel is minus
    the compression rate.
  * hard (2000 mA) when v_body * v_rel > 0, i.e. when the damper force
    -c * v_rel opposes the body velocity as a sky-hook damper would; otherwise
    soft (200 mA).

Fail-safe (DCU_FailSafe 1, all currents 1000 mA, DCU_State 2) while IgnitionOn
is 0 or has never been received, or while no good VehicleSpeed has come for
more than 4 consecutive good BodyAcc frames. The DCU returns to control (state
1) on the first BodyAcc at which both conditions hold again.
"""

import argparse
import json
import signal
import sys
import time

import e2e.p01
import e2e.p02

HARD_MA = 2000
SOFT_MA = 200
FAILSAFE_MA = 1000
DT_S = 0.010  # one BodyAcc period
TAU_S = 1.0  # leak time constant of the body velocity estimate
DEFL_DT_S = 0.020  # one SuspDefl period
SPEED_TIMEOUT_TICKS = 4  # fail-safe after more than this many BodyAcc without speed
STATUS_EVERY = 10  # DcuStatus with every 10th DamperCmd

STATE_INIT, STATE_ACTIVE, STATE_FAILSAFE = 0, 1, 2
STATE_NAMES = {STATE_INIT: "Init", STATE_ACTIVE: "Active", STATE_FAILSAFE: "FailSafe"}
CORNERS = ("FL", "FR", "RL", "RR")

P1_BOTH = e2e.p01.E2E_P01_DATAID_BOTH
P1_ALT = e2e.p01.E2E_P01_DATAID_ALT
P1_LOW = e2e.p01.E2E_P01_DATAID_LOW


def crc8_smbus(data):
    """CRC-8/SMBUS: poly 0x07, init 0x00, not reflected, xorout 0x00."""
    crc = 0
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def _without(data, crc_byte):
    """A buffer with a zero CRC byte first, then every payload byte but the CRC
    byte in order: the layout the e2e package computes on (CRC at byte 0)."""
    buf = bytearray(len(data))
    buf[1 : crc_byte + 1] = data[:crc_byte]
    buf[crc_byte + 1 :] = data[crc_byte + 1 :]
    return buf


def p1_crc(data, data_id, mode, crc_byte=0, counter_bit=8):
    """AUTOSAR E2E Profile 1 CRC with any CRCOffset (crc_byte * 8) and
    CounterOffset (counter_bit): CRC-8 SAE J1850 (init 0x00, xorout 0x00) over
    the data ID byte(s) the mode selects, then every payload byte but the CRC
    byte, in order."""
    if mode == P1_ALT:
        counter = (data[counter_bit >> 3] >> (counter_bit & 7)) & 0x0F
        data_id = (data_id >> 8) & 0xFF if counter & 1 else data_id & 0xFF
        mode = P1_LOW
    buf = _without(data, crc_byte)
    e2e.p01.e2e_p01_protect(buf, data_id, data_id_mode=mode, increment_counter=False)
    return buf[0]


def p2_crc(data, data_id_list, crc_byte=0, counter_bit=8):
    """AUTOSAR E2E Profile 2 CRC with the header anywhere: CRC-8H2F (init 0xFF,
    xorout 0xFF) over every payload byte but the CRC byte, in order, then
    data_id_list[counter]."""
    counter = (data[counter_bit >> 3] >> (counter_bit & 7)) & 0x0F
    buf = _without(data, crc_byte)
    e2e.p02.e2e_p02_protect(buf, _P2_LISTS[data_id_list[counter]], increment_counter=False)
    return buf[0]


# A 16-entry data-ID list holding one ID, so that the package takes the ID
# for the counter read here, wherever the counter is in the payload.
_P2_LISTS = tuple(bytes([i]) * 16 for i in range(256))


class Protection:
    """How one message is protected: algorithm, CRC byte, counter position and
    modulus (15 for Profile 1, whose counter runs 0..14; 16 otherwise)."""

    def __init__(self, kind, crc_byte, counter_bit, data_id=None, mode=None, length=8):
        self.kind = kind
        self.crc_byte = crc_byte
        self.counter_byte = counter_bit >> 3
        self.counter_shift = counter_bit & 7
        self.counter_bit = counter_bit
        self.modulus = 15 if kind == "p1" else 16
        self.data_id = data_id
        self.mode = mode
        self.length = length

    def crc(self, data):
        if self.kind == "p1":
            return p1_crc(data, self.data_id, self.mode, self.crc_byte, self.counter_bit)
        if self.kind == "p2":
            return p2_crc(data, self.data_id, self.crc_byte, self.counter_bit)
        return crc8_smbus(data[: self.crc_byte] + data[self.crc_byte + 1 :])

    def counter(self, data):
        return (data[self.counter_byte] >> self.counter_shift) & 0x0F

    def check(self, data):
        """True when the length and CRC are right."""
        return len(data) == self.length and self.crc(data) == data[self.crc_byte]

    def protect(self, data, counter):
        """Writes `counter` and then the CRC into the bytearray `data`."""
        mask = 0x0F << self.counter_shift
        b = self.counter_byte
        data[b] = (data[b] & ~mask & 0xFF) | ((counter & 0x0F) << self.counter_shift)
        data[self.crc_byte] = self.crc(data)


BODY_ACC_IDS = bytes(0x41 + i for i in range(16))

RX_PROTECTION = {
    "BodyAcc": Protection("p2", crc_byte=7, counter_bit=48, data_id=BODY_ACC_IDS),
    "BodyRates": Protection("smbus", crc_byte=7, counter_bit=48),
    "VehicleSpeed": Protection("p1", crc_byte=0, counter_bit=8, data_id=0x0130, mode=P1_BOTH),
}
DAMPER_CMD_PROTECTION = Protection("p1", crc_byte=7, counter_bit=48, data_id=0x0200, mode=P1_ALT)


class SequenceMonitor:
    """E2E counters of one received message. A frame is usable when its CRC
    is right and its counter is not a repetition; a jump counts the frames
    lost and the frame is still used."""

    __slots__ = ("protection", "ok", "crc", "invalid_counter", "repeated", "lost", "last")

    def __init__(self, protection):
        self.protection = protection
        self.ok = self.crc = self.invalid_counter = self.repeated = self.lost = 0
        self.last = None

    def judge(self, data):
        """Returns (usable, errors counted for this frame)."""
        p = self.protection
        if not p.check(data):
            self.crc += 1
            return False, 1
        c = p.counter(data)
        if c >= p.modulus:
            self.invalid_counter += 1
            return False, 1
        last = self.last
        if last is None:
            self.last = c
            self.ok += 1
            return True, 0
        delta = (c - last) % p.modulus
        if delta == 0:
            self.repeated += 1
            return False, 1
        self.last = c
        self.ok += 1
        if delta > 1:
            self.lost += delta - 1
            return True, delta - 1
        return True, 0

    def report(self):
        return {
            "ok": self.ok,
            "crc": self.crc,
            "invalid_counter": self.invalid_counter,
            "repeated": self.repeated,
            "lost": self.lost,
        }


class DcuLogic:
    """The DCU's state machine and control law on decoded signals (dicts of
    physical values, as cantools decodes them). No I/O, no clock."""

    def __init__(self):
        self.state = STATE_INIT
        self.ignition = None  # None: never received
        # Good BodyAcc since the last good VehicleSpeed (None: never had one).
        self.ticks_since_speed = None
        self.speed_fresh = False
        self.v_body = [0.0, 0.0, 0.0, 0.0]  # m/s, upward positive
        self.defl_prev = None  # m, compression positive
        self.defl_rate = [0.0, 0.0, 0.0, 0.0]  # m/s, compression rate
        self.ticks = 0
        self.fail_safe_ticks = 0
        self.fail_safe_entries = 0
        self.speed_timeouts = 0
        self.e2e_errors = 0
        self.body_rates = None
        self.speed_kmh = None

    def note_e2e_errors(self, n):
        self.e2e_errors += n

    def on_ignition(self, sig):
        self.ignition = bool(sig["IgnitionOn"])

    def on_vehicle_speed(self, sig):
        """A good VehicleSpeed (E2E passed)."""
        self.speed_kmh = sig["VehSpeed"]
        self.ticks_since_speed = 0

    def on_body_rates(self, sig):
        self.body_rates = (sig["RollRate"], sig["PitchRate"], sig["YawRate"])

    def on_susp_defl(self, sig):
        x = [sig["Defl_" + c] * 1e-3 for c in CORNERS]
        prev = self.defl_prev
        if prev is not None:
            self.defl_rate = [(x[i] - prev[i]) / DEFL_DT_S for i in range(4)]
        self.defl_prev = x

    def on_body_acc(self, sig):
        """A good BodyAcc: one control step. Returns the DamperCmd signals
        (without counter and CRC) and the DcuStatus signals or None."""
        self.ticks += 1
        keep = 1.0 - DT_S / TAU_S
        v = self.v_body
        for i, c in enumerate(CORNERS):
            v[i] = v[i] * keep + sig["AccZ_" + c] * DT_S

        since = self.ticks_since_speed
        speed_ok = since is not None and since <= SPEED_TIMEOUT_TICKS
        if since is not None:
            self.ticks_since_speed = since + 1
        if self.speed_fresh and not speed_ok:
            self.speed_timeouts += 1
        self.speed_fresh = speed_ok

        if self.ignition and speed_ok:
            self.state = STATE_ACTIVE
            cur = []
            for i in range(4):
                v_rel = -self.defl_rate[i]  # v_body - v_wheel
                cur.append(HARD_MA if v[i] * v_rel > 0.0 else SOFT_MA)
            fail_safe = 0
        else:
            if self.state != STATE_FAILSAFE:
                self.fail_safe_entries += 1
            self.state = STATE_FAILSAFE
            self.fail_safe_ticks += 1
            cur = [FAILSAFE_MA] * 4
            fail_safe = 1

        cmd = {
            "I_FL": cur[0],
            "I_FR": cur[1],
            "I_RL": cur[2],
            "I_RR": cur[3],
            "DCU_FailSafe": fail_safe,
        }
        status = None
        if self.ticks % STATUS_EVERY == 0:
            status = {
                "DCU_State": self.state,
                "DCU_E2eErrors": min(self.e2e_errors, 0xFFFF),
                "DCU_SpeedTimeouts": min(self.speed_timeouts, 0xFFFF),
            }
        return cmd, status

    def feed(self, name, sig):
        """Dispatches one decoded, good frame; returns [(message, signals)] to send."""
        if name == "BodyAcc":
            cmd, status = self.on_body_acc(sig)
            # The status first: a lockstep bench waits for the command, and
            # then has everything this step sent.
            out = [] if status is None else [("DcuStatus", status)]
            out.append(("DamperCmd", cmd))
            return out
        if name == "SuspDefl":
            self.on_susp_defl(sig)
        elif name == "VehicleSpeed":
            self.on_vehicle_speed(sig)
        elif name == "Ignition":
            self.on_ignition(sig)
        elif name == "BodyRates":
            self.on_body_rates(sig)
        return []


class Ecu:
    """Frames in, frames out: E2E checks, decoding, the logic, encoding and
    protection of the DCU's own messages. No socket."""

    RX = ("BodyAcc", "BodyRates", "SuspDefl", "VehicleSpeed", "Ignition")

    def __init__(self, db):
        self.db = db
        self.logic = DcuLogic()
        self.rx = {}  # frame id -> (name, monitor or None)
        self.frames = {name: 0 for name in self.RX}
        self.monitors = {}
        for name in self.RX:
            m = db.get_message_by_name(name)
            mon = SequenceMonitor(RX_PROTECTION[name]) if name in RX_PROTECTION else None
            if mon is not None:
                self.monitors[name] = mon
            self.rx[m.frame_id] = (name, mon)
        self.cmd_msg = db.get_message_by_name("DamperCmd")
        self.status_msg = db.get_message_by_name("DcuStatus")
        self.cmd_counter = 0
        self.commands_sent = 0
        self.status_sent = 0
        self.malformed = 0
        self.other = 0

    def rx_ids(self):
        return sorted(self.rx)

    def on_frame(self, frame_id, data):
        """One received frame; returns [(frame id, payload bytes)] to send."""
        entry = self.rx.get(frame_id)
        if entry is None:
            self.other += 1
            return ()
        name, mon = entry
        self.frames[name] += 1
        if mon is not None:
            usable, errors = mon.judge(data)
            if errors:
                self.logic.note_e2e_errors(errors)
            if not usable:
                return ()
        try:
            sig = self.db.decode_message(frame_id, data, decode_choices=False)
        except Exception:
            self.malformed += 1
            return ()
        out = self.logic.feed(name, sig)
        if not out:
            return ()
        return [self._encode(m, s) for m, s in out]

    def _encode(self, name, sig):
        if name == "DamperCmd":
            sig["DCU_Counter"] = self.cmd_counter
            sig["DCU_Crc"] = 0
            data = bytearray(self.cmd_msg.encode(sig))
            DAMPER_CMD_PROTECTION.protect(data, self.cmd_counter)
            self.cmd_counter = (self.cmd_counter + 1) % DAMPER_CMD_PROTECTION.modulus
            return self.cmd_msg.frame_id, bytes(data)
        return self.status_msg.frame_id, self.status_msg.encode(sig)

    def sent(self, frame_id):
        if frame_id == self.cmd_msg.frame_id:
            self.commands_sent += 1
        else:
            self.status_sent += 1

    def report(self):
        lg = self.logic
        return {
            "frames": dict(self.frames, other=self.other),
            "e2e_errors": {name: mon.report() for name, mon in self.monitors.items()},
            "malformed": self.malformed,
            "commands_sent": self.commands_sent,
            "status_sent": self.status_sent,
            "ticks": lg.ticks,
            "fail_safe_ticks": lg.fail_safe_ticks,
            "fail_safe_entries": lg.fail_safe_entries,
            "speed_timeouts": lg.speed_timeouts,
            "e2e_errors_total": lg.e2e_errors,
            "final_state": STATE_NAMES[lg.state],
        }


def main(argv=None):
    ap = argparse.ArgumentParser(description="Damper control unit on SocketCAN.")
    ap.add_argument("--iface", default="vcan0")
    ap.add_argument("--dbc", default="damper_ecu.dbc")
    ap.add_argument("--report", help="write the summary here as JSON")
    ap.add_argument("--max-s", type=float, help="stop after this many seconds")
    args = ap.parse_args(argv)

    import can
    import cantools

    db = cantools.database.load_file(args.dbc)
    ecu = Ecu(db)
    stop = []

    def on_signal(signum, _frame):
        stop.append(signum)

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in ecu.rx_ids()]
    bus = can.Bus(interface="socketcan", channel=args.iface, can_filters=filters)
    send_errors = 0
    deadline = None if args.max_s is None else time.monotonic() + args.max_s
    print(f"damper-ecu: listening on {args.iface}", file=sys.stderr, flush=True)
    Message = can.Message
    recv = bus.recv
    send = bus.send
    on_frame = ecu.on_frame
    try:
        while not stop:
            msg = recv(0.1)
            if msg is None:
                if deadline is not None and time.monotonic() >= deadline:
                    break
                continue
            if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
                continue
            for fid, payload in on_frame(msg.arbitration_id, msg.data):
                try:
                    send(Message(arbitration_id=fid, data=payload, is_extended_id=False))
                    ecu.sent(fid)
                except can.CanError:
                    send_errors += 1
            if deadline is not None and time.monotonic() >= deadline:
                break
    finally:
        bus.shutdown()
        report = ecu.report()
        report["send_errors"] = send_errors
        text = json.dumps(report, indent=2)
        if args.report:
            with open(args.report, "w") as f:
                f.write(text + "\n")
        print(text, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
