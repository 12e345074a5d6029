#!/usr/bin/env python3
"""Checks of the damper ECU that need no CAN bus.

    python3 test_ecu.py        (exits 0 when every check passes, else 1)
    python3 -m pytest test_ecu.py
"""

import os
import random
import sys
import traceback

import cantools
import e2e.p01
import e2e.p02

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import ecu  # noqa: E402

DBC = os.path.join(HERE, "damper_ecu.dbc")
DB = cantools.database.load_file(DBC, strict=True)  # strict: refuses overlapping signals

I, M = "little_endian", "big_endian"
# name: (id, length, cycle ms, sender, receiver, [(signal, start, length, order, signed, scale, min, max, unit)])
MESSAGES = {
    "BodyAcc": (0x120, 8, 10, "BENCH", "DCU", [
        ("AccZ_FL", 0, 12, I, True, 0.02, -40.96, 40.94, "m/s^2"),
        ("AccZ_FR", 12, 12, I, True, 0.02, -40.96, 40.94, "m/s^2"),
        ("AccZ_RL", 24, 12, I, True, 0.02, -40.96, 40.94, "m/s^2"),
        ("AccZ_RR", 36, 12, I, True, 0.02, -40.96, 40.94, "m/s^2"),
        ("BodyAcc_Counter", 48, 4, I, False, 1, 0, 15, ""),
        ("BodyAcc_Crc", 56, 8, I, False, 1, 0, 255, ""),
    ]),
    "BodyRates": (0x121, 8, 20, "BENCH", "DCU", [
        ("RollRate", 7, 16, M, True, 0.01, -327.68, 327.67, "deg/s"),
        ("PitchRate", 23, 16, M, True, 0.01, -327.68, 327.67, "deg/s"),
        ("YawRate", 39, 16, M, True, 0.01, -327.68, 327.67, "deg/s"),
        ("BodyRates_Counter", 48, 4, I, False, 1, 0, 15, ""),
        ("BodyRates_Crc", 56, 8, I, False, 1, 0, 255, ""),
    ]),
    "SuspDefl": (0x122, 8, 20, "BENCH", "DCU", [
        ("Defl_" + c, 7 + 16 * k, 16, M, True, 0.01, -327.68, 327.67, "mm")
        for k, c in enumerate(ecu.CORNERS)
    ]),
    "VehicleSpeed": (0x130, 8, 20, "BENCH", "DCU", [
        ("VehSpeed_Crc", 0, 8, I, False, 1, 0, 255, ""),
        ("VehSpeed_Counter", 8, 4, I, False, 1, 0, 14, ""),
        ("VehSpeed", 16, 16, I, False, 0.01, 0, 655.35, "km/h"),
    ]),
    "Ignition": (0x140, 8, 100, "BENCH", "DCU", [
        ("IgnitionOn", 0, 1, I, False, 1, 0, 1, ""),
    ]),
    "DamperCmd": (0x200, 8, 10, "DCU", "BENCH", [
        ("I_FL", 7, 12, M, False, 1, 0, 2500, "mA"),
        ("I_FR", 11, 12, M, False, 1, 0, 2500, "mA"),
        ("I_RL", 24, 12, I, False, 1, 0, 2500, "mA"),
        ("I_RR", 36, 12, I, False, 1, 0, 2500, "mA"),
        ("DCU_Counter", 48, 4, I, False, 1, 0, 14, ""),
        ("DCU_FailSafe", 52, 4, I, False, 1, 0, 15, ""),
        ("DCU_Crc", 56, 8, I, False, 1, 0, 255, ""),
    ]),
    "DcuStatus": (0x210, 8, 100, "DCU", "BENCH", [
        ("DCU_State", 0, 4, I, False, 1, 0, 2, ""),
        ("DCU_E2eErrors", 8, 16, I, False, 1, 0, 65535, ""),
        ("DCU_SpeedTimeouts", 24, 16, I, False, 1, 0, 65535, ""),
    ]),
}


# --- independent references, written from the algorithms' definitions -------

def crc8_ref(data, poly, init, xorout):
    crc = init
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ xorout


def p1_ref(data, data_id, mode, crc_byte, counter_bit):
    counter = (data[counter_bit // 8] >> (counter_bit % 8)) & 0x0F
    lo, hi = data_id & 0xFF, data_id >> 8
    if mode == "both":
        ids = [lo, hi]
    else:  # alternating
        ids = [hi] if counter % 2 else [lo]
    body = list(data[:crc_byte]) + list(data[crc_byte + 1:])
    return crc8_ref(ids + body, 0x1D, 0x00, 0x00)


def p2_ref(data, data_id_list, crc_byte, counter_bit):
    counter = (data[counter_bit // 8] >> (counter_bit % 8)) & 0x0F
    body = list(data[:crc_byte]) + list(data[crc_byte + 1:])
    return crc8_ref(body + [data_id_list[counter]], 0x2F, 0xFF, 0xFF)


def payloads(n, seed=1):
    rnd = random.Random(seed)
    return [bytearray(rnd.randrange(256) for _ in range(8)) for _ in range(n)]


def bits_of(sig):
    if sig.byte_order == I:
        return set(range(sig.start, sig.start + sig.length))
    out, b = set(), sig.start
    for _ in range(sig.length):
        out.add(b)
        b = b - 1 if b % 8 else b + 15
    return out


# --- the DBC -----------------------------------------------------------------

def test_dbc_messages_and_signals():
    assert sorted(n.name for n in DB.nodes) == ["BENCH", "DCU"]
    assert sorted(m.name for m in DB.messages) == sorted(MESSAGES)
    for name, (fid, length, cycle, sender, receiver, sigs) in MESSAGES.items():
        m = DB.get_message_by_name(name)
        assert (m.frame_id, m.length, m.cycle_time, m.senders) == (fid, length, cycle, [sender]), name
        assert not m.is_extended_frame and not m.is_multiplexed(), name
        assert m.comment, name
        assert [s.name for s in m.signals] == [s[0] for s in sigs], name
        for sn, start, ln, order, signed, scale, lo, hi, unit in sigs:
            s = m.get_signal_by_name(sn)
            got = (s.start, s.length, s.byte_order, s.is_signed, s.scale, s.offset, s.minimum, s.maximum, s.unit or "")
            assert got == (start, ln, order, signed, scale, 0, lo, hi, unit), (sn, got)
            assert s.receivers == [receiver], sn
        used = [bits_of(s) for s in m.signals]
        assert sum(len(u) for u in used) == len(set().union(*used)), name + ": overlap"
        assert max(set().union(*used)) < 8 * length, name
    cmd = DB.get_message_by_name("DamperCmd")
    assert set().union(*(bits_of(s) for s in cmd.signals)) == set(range(64))
    assert DB.get_message_by_name("Ignition").get_signal_by_name("IgnitionOn").raw_initial == 0
    st = DB.get_message_by_name("DcuStatus").get_signal_by_name("DCU_State")
    assert {k: str(v) for k, v in st.choices.items()} == {0: "Init", 1: "Active", 2: "FailSafe"}
    for name, word in [("BodyAcc", "Profile 2"), ("BodyRates", "SMBUS"), ("VehicleSpeed", "Profile 1"),
                       ("DamperCmd", "ALTERNATING"), ("SuspDefl", "No E2E"), ("Ignition", "No E2E"),
                       ("DcuStatus", "No E2E")]:
        assert word in DB.get_message_by_name(name).comment, name


def test_dbc_round_trip():
    for m in DB.messages:
        sig = {s.name: (s.maximum if s.maximum is not None else 0) for s in m.signals}
        back = m.decode(m.encode(sig), decode_choices=False)
        for k, v in sig.items():
            assert abs(back[k] - v) < 1e-9, (m.name, k, back[k], v)


# --- CRCs and E2E profiles ---------------------------------------------------

def test_crc8_smbus_check_value():
    assert ecu.crc8_smbus(b"123456789") == 0xF4
    assert crc8_ref(b"123456789", 0x07, 0, 0) == 0xF4
    assert crc8_ref(b"123456789", 0x1D, 0xFF, 0xFF) == 0x4B  # SAE J1850 catalog check
    assert crc8_ref(b"123456789", 0x2F, 0xFF, 0xFF) == 0xDF  # 8H2F catalog check


def test_p1_matches_package():
    for k, data in enumerate(payloads(30)):
        data[1] = (data[1] & 0xF0) | (k % 15)  # every valid counter, both parities
        for data_id, mode, ref_mode in [(0x0130, ecu.P1_BOTH, "both"), (0x0200, ecu.P1_ALT, "alt"),
                                        (0x1234, ecu.P1_ALT, "alt")]:
            pkg = bytearray(data)
            e2e.p01.e2e_p01_protect(pkg, data_id, data_id_mode=mode, increment_counter=False)
            ours = bytearray(data)
            p = ecu.Protection("p1", crc_byte=0, counter_bit=8, data_id=data_id, mode=mode)
            p.protect(ours, data[1] & 0x0F)
            assert ours == pkg, (data.hex(), ours.hex(), pkg.hex())
            assert pkg[0] == p1_ref(pkg, data_id, ref_mode, 0, 8)
            assert p.check(pkg) and e2e.p01.e2e_p01_check(pkg, data_id, data_id_mode=mode)
            for bit in (0, 13, 63):
                bad = bytearray(pkg)
                bad[bit // 8] ^= 1 << (bit % 8)
                assert not p.check(bad), bit
                assert not e2e.p01.e2e_p01_check(bad, data_id, data_id_mode=mode), bit


def test_p2_matches_package():
    ids = ecu.BODY_ACC_IDS
    for data in payloads(20, seed=2):
        pkg = bytearray(data)
        e2e.p02.e2e_p02_protect(pkg, ids, increment_counter=False)
        p = ecu.Protection("p2", crc_byte=0, counter_bit=8, data_id=ids)
        ours = bytearray(data)
        p.protect(ours, data[1] & 0x0F)
        assert ours == pkg, (ours.hex(), pkg.hex())
        assert pkg[0] == p2_ref(pkg, ids, 0, 8)
        assert p.check(pkg) and e2e.p02.e2e_p02_check(pkg, ids, length=8)
        for bit in (0, 9, 40):
            bad = bytearray(pkg)
            bad[bit // 8] ^= 1 << (bit % 8)
            assert not p.check(bad)
            assert not e2e.p02.e2e_p02_check(bad, ids, length=8)


def test_relocated_headers_match_reference():
    """The layouts of damper_ecu.dbc: CRC in byte 7, counter in bits 48..51."""
    cases = [
        (ecu.RX_PROTECTION["BodyAcc"], lambda d: p2_ref(d, ecu.BODY_ACC_IDS, 7, 48)),
        (ecu.DAMPER_CMD_PROTECTION, lambda d: p1_ref(d, 0x0200, "alt", 7, 48)),
        (ecu.RX_PROTECTION["VehicleSpeed"], lambda d: p1_ref(d, 0x0130, "both", 0, 8)),
        (ecu.RX_PROTECTION["BodyRates"], lambda d: crc8_ref(d[:7], 0x07, 0, 0)),
    ]
    for p, ref in cases:
        for n, data in enumerate(payloads(30, seed=3)):
            p.protect(data, n % p.modulus)
            assert p.counter(data) == n % p.modulus
            assert data[p.crc_byte] == ref(data), (p.kind, data.hex())
            assert p.check(data)
            for bit in range(64):
                bad = bytearray(data)
                bad[bit // 8] ^= 1 << (bit % 8)
                assert not p.check(bad), (p.kind, bit)
    # Alternating mode really alternates: counters 0 and 1 use different ID bytes.
    d = bytearray(8)
    assert ecu.p1_crc(d, 0x0200, ecu.P1_ALT, 7, 48) == crc8_ref([0x00] + [0] * 7, 0x1D, 0, 0)
    d[6] = 1
    assert ecu.p1_crc(d, 0x0200, ecu.P1_ALT, 7, 48) == crc8_ref([0x02, 0, 0, 0, 0, 0, 0, 1], 0x1D, 0, 0)


def test_sequence_monitor():
    p = ecu.RX_PROTECTION["VehicleSpeed"]
    mon = ecu.SequenceMonitor(p)

    def frame(counter, corrupt=False):
        d = bytearray(8)
        d[2] = 0x10
        p.protect(d, counter)
        if corrupt:
            d[3] ^= 0x04
        return d

    seq = [frame(13), frame(14), frame(0), frame(0), frame(1, corrupt=True), frame(2), frame(15)]
    got = [mon.judge(d) for d in seq]
    assert got == [(True, 0), (True, 0), (True, 0), (False, 1), (False, 1), (True, 1), (False, 1)], got
    assert mon.report() == {"ok": 4, "crc": 1, "invalid_counter": 1, "repeated": 1, "lost": 1}
    mon2 = ecu.SequenceMonitor(ecu.RX_PROTECTION["BodyRates"])
    for c in (14, 15, 0):  # 16-value counter: 15 is valid
        d = bytearray(8)
        ecu.RX_PROTECTION["BodyRates"].protect(d, c)
        assert mon2.judge(d) == (True, 0)


# --- the state machine and the law -------------------------------------------

ACC0 = {"AccZ_FL": 0.0, "AccZ_FR": 0.0, "AccZ_RL": 0.0, "AccZ_RR": 0.0}
DEFL0 = {"Defl_FL": 0.0, "Defl_FR": 0.0, "Defl_RL": 0.0, "Defl_RR": 0.0}
SPEED = {"VehSpeed": 50.0}


def tick(logic, acc=ACC0):
    out = logic.feed("BodyAcc", dict(acc))
    # The command goes last, after any status.
    assert out[-1][0] == "DamperCmd"
    return out[-1][1]


def test_fail_safe_and_recovery():
    lg = ecu.DcuLogic()
    assert lg.state == ecu.STATE_INIT
    cmd = tick(lg)  # no ignition, no speed
    assert lg.state == ecu.STATE_FAILSAFE and cmd["DCU_FailSafe"] == 1
    assert [cmd[k] for k in ("I_FL", "I_FR", "I_RL", "I_RR")] == [1000] * 4
    lg.feed("VehicleSpeed", SPEED)
    tick(lg)
    assert lg.state == ecu.STATE_FAILSAFE  # speed but no ignition
    lg.feed("Ignition", {"IgnitionOn": 1})
    lg.feed("VehicleSpeed", SPEED)
    cmd = tick(lg)
    assert lg.state == ecu.STATE_ACTIVE and cmd["DCU_FailSafe"] == 0
    assert [cmd[k] for k in ("I_FL", "I_FR", "I_RL", "I_RR")] == [200] * 4
    assert lg.fail_safe_entries == 1 and lg.speed_timeouts == 0
    for _ in range(4):  # 4 BodyAcc without speed: still active
        tick(lg)
        assert lg.state == ecu.STATE_ACTIVE
    cmd = tick(lg)  # the 5th
    assert lg.state == ecu.STATE_FAILSAFE and cmd["DCU_FailSafe"] == 1
    assert lg.speed_timeouts == 1 and lg.fail_safe_entries == 2
    for _ in range(10):
        tick(lg)
    assert lg.speed_timeouts == 1 and lg.fail_safe_entries == 2
    lg.feed("VehicleSpeed", SPEED)
    cmd = tick(lg)
    assert lg.state == ecu.STATE_ACTIVE and cmd["DCU_FailSafe"] == 0
    lg.feed("Ignition", {"IgnitionOn": 0})
    lg.feed("VehicleSpeed", SPEED)
    tick(lg)
    assert lg.state == ecu.STATE_FAILSAFE and lg.fail_safe_entries == 3


def test_status_every_tenth():
    lg = ecu.DcuLogic()
    lg.note_e2e_errors(3)
    outs = [lg.feed("BodyAcc", dict(ACC0)) for _ in range(20)]
    with_status = [i + 1 for i, o in enumerate(outs) if len(o) == 2]
    assert with_status == [10, 20]
    assert outs[9][0] == ("DcuStatus", {"DCU_State": 2, "DCU_E2eErrors": 3, "DCU_SpeedTimeouts": 0})


def test_skyhook_sign():
    def run(acc_sign, defl_step_mm):
        lg = ecu.DcuLogic()
        lg.feed("Ignition", {"IgnitionOn": 1})
        lg.feed("SuspDefl", dict(DEFL0))
        lg.feed("SuspDefl", {k: defl_step_mm for k in DEFL0})
        lg.feed("VehicleSpeed", SPEED)
        cmd = tick(lg, {k: acc_sign * 1.0 for k in ACC0})
        return [cmd[k] for k in ("I_FL", "I_FR", "I_RL", "I_RR")]

    # Body moving up while the suspension extends (compression rate < 0): the
    # body moves away from the wheel, v_rel > 0, the damper pulls the body down: hard.
    assert run(+1, -1.0) == [2000] * 4
    # Body moving up while the suspension compresses: the damper would push it up: soft.
    assert run(+1, +1.0) == [200] * 4
    # Body moving down while compressing: v_rel < 0, damper pushes the body up: hard.
    assert run(-1, +1.0) == [2000] * 4
    assert run(-1, -1.0) == [200] * 4
    # The estimate leaks: a constant 1 m/s^2 for 1 s gives (1 - 0.99^100) m/s.
    lg = ecu.DcuLogic()
    for _ in range(100):
        tick(lg, {k: 1.0 for k in ACC0})
    assert abs(lg.v_body[0] - (1 - 0.99 ** 100)) < 1e-12


# --- the whole ECU on frames -------------------------------------------------

class Bench:
    """Builds the bench's frames the way damper_ecu.dbc says."""

    def __init__(self):
        self.counters = {}

    def frame(self, name, sig, counter=None, corrupt=False):
        m = DB.get_message_by_name(name)
        full = {s.name: 0 for s in m.signals}
        full.update(sig)
        data = bytearray(m.encode(full))
        p = ecu.RX_PROTECTION.get(name)
        if p is not None:
            c = self.counters.get(name, 0) if counter is None else counter
            self.counters[name] = (c + 1) % p.modulus
            p.protect(data, c)
        if corrupt:
            data[2] ^= 0x20
        return m.frame_id, bytes(data)


def scenario():
    b = Bench()
    frames = []
    for k in range(60):
        if k % 10 == 0:
            frames.append(b.frame("Ignition", {"IgnitionOn": 1 if k < 40 else 0}))
        if k % 2 == 0:
            frames.append(b.frame("SuspDefl", {f"Defl_{c}": 5.0 * ((k // 2) % 3 - 1) for c in ecu.CORNERS}))
            frames.append(b.frame("BodyRates", {"RollRate": 1.5, "PitchRate": -2.0, "YawRate": 0.25}))
            if not 12 <= k < 24:
                frames.append(b.frame("VehicleSpeed", {"VehSpeed": 72.5}))
        frames.append(b.frame("BodyAcc", {f"AccZ_{c}": 0.5 * ((k % 7) - 3) for c in ecu.CORNERS},
                              corrupt=(k == 30)))
    return frames


def run_ecu(frames):
    e = ecu.Ecu(DB)
    out = []
    for fid, data in frames:
        for o in e.on_frame(fid, data):
            e.sent(o[0])
            out.append(o)
    return e, out


def test_ecu_on_frames():
    frames = scenario()
    e, out = run_ecu(frames)
    cmd_msg = DB.get_message_by_name("DamperCmd")
    cmds = [d for fid, d in out if fid == 0x200]
    assert len(cmds) == 59  # one per good BodyAcc; the corrupt one is dropped
    for n, d in enumerate(cmds):
        assert d[7] == p1_ref(d, 0x0200, "alt", 7, 48), n
        assert d[6] & 0x0F == n % 15
        sig = cmd_msg.decode(d, decode_choices=False)
        assert sig["DCU_Counter"] == n % 15
        if sig["DCU_FailSafe"]:
            assert [sig[k] for k in ("I_FL", "I_FR", "I_RL", "I_RR")] == [1000] * 4
        else:
            assert all(sig[k] in (200, 2000) for k in ("I_FL", "I_FR", "I_RL", "I_RR"))
    r = e.report()
    assert r["frames"] == {"BodyAcc": 60, "BodyRates": 30, "SuspDefl": 30, "VehicleSpeed": 24,
                           "Ignition": 6, "other": 0}
    # The corrupt BodyAcc counts once as a CRC error and once as lost in the counter sequence.
    assert r["e2e_errors"]["BodyAcc"] == {"ok": 59, "crc": 1, "invalid_counter": 0, "repeated": 0, "lost": 1}
    assert r["e2e_errors_total"] == 2
    assert r["commands_sent"] == 59 and r["status_sent"] == 5
    # Failsafe: tick 1 (ignition and speed both present from the start: active),
    # speed gap from k=12 to 23 -> fail-safe at k=15, back at k=24; ignition off at k=40.
    fs = [DB.decode_message(0x200, d)["DCU_FailSafe"] for d in cmds]
    ks = [k for k in range(60) if k != 30]
    first_fs = [k for k, f in zip(ks, fs) if f]
    assert first_fs[0] == 15 and 24 not in first_fs and first_fs[-1] == 59, first_fs
    assert r["speed_timeouts"] == 1 and r["fail_safe_entries"] == 2 and r["final_state"] == "FailSafe"
    statuses = [DB.decode_message(0x210, d, decode_choices=False) for fid, d in out if fid == 0x210]
    assert statuses[-1] == {"DCU_State": 2, "DCU_E2eErrors": 2, "DCU_SpeedTimeouts": 1}


def test_deterministic():
    frames = scenario()
    assert run_ecu(frames)[1] == run_ecu(frames)[1]


def test_unknown_and_short_frames():
    e = ecu.Ecu(DB)
    assert e.on_frame(0x7FF, b"\x00" * 8) == ()
    assert e.on_frame(0x120, b"\x00" * 4) == ()  # too short for its E2E check
    assert e.on_frame(0x140, b"\x01") == ()  # too short to decode
    r = e.report()
    assert r["frames"]["other"] == 1 and r["e2e_errors"]["BodyAcc"]["crc"] == 1 and r["malformed"] == 1


def main():
    tests = [(n, f) for n, f in sorted(globals().items()) if n.startswith("test_") and callable(f)]
    passed = failed = 0
    for name, f in tests:
        try:
            f()
            passed += 1
            print(f"ok   {name}")
        except Exception:
            failed += 1
            print(f"FAIL {name}")
            traceback.print_exc()
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
