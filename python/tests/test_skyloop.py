"""The skyloop package against independent references: the ``skyloop``
binary's own output for the same schedule (its messages, summary.json,
trace.csv, verdicts.json), and the recording read by the third-party Python
``mcap`` package. Runs with pytest, or alone (``python3 test_skyloop.py``).

The binary comes from ``SKYLOOP_BIN`` (default: the workspace's
``target/release/skyloop``). Every file goes to a temporary folder."""

import json
import math
import os
import subprocess
import tempfile
from pathlib import Path

import skyloop

REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("SKYLOOP_BIN", REPO / "target/release/skyloop"))
RIDE = REPO / "schedules/ride_grade_b_80kmh.toml"
SHORT = {"duration_s": 0.5}


def cli(*args, check=True):
    """The binary's exit status, stdout and stderr."""
    p = subprocess.run([os.fspath(BIN), *map(os.fspath, args)], capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"skyloop {' '.join(map(str, args))}: exit {p.returncode}\n{p.stderr}")
    return p


def cli_error(*args):
    """The message the binary prints for a refused input."""
    p = cli(*args, check=False)
    assert p.returncode == 2, p
    line = p.stderr.strip().splitlines()[-1]
    assert line.startswith("skyloop: error: "), line
    return line[len("skyloop: error: "):]


def absolute(text, folder):
    """A schedule's text with its relative file names made absolute."""
    return text.replace('"../', f'"{folder.parent}/')


def shm_files():
    return set(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else set()


def test_a_bad_key_is_refused_with_the_clis_message_naming_file_line_and_key():
    with tempfile.TemporaryDirectory() as tmp:
        bad = Path(tmp) / "bad.toml"
        text = absolute(RIDE.read_text(), RIDE.parent).replace("speed_kmh = 80.0", "speed_kmh = -80.0")
        bad.write_text(text)
        line = next(i for i, l in enumerate(text.splitlines(), 1) if l.startswith("speed_kmh"))
        try:
            skyloop.load(bad)
        except skyloop.ScheduleError as e:
            got = str(e)
        else:
            raise AssertionError("a negative speed was accepted")
        assert isinstance(skyloop.ScheduleError("x"), ValueError)
        assert got.startswith(f"{bad}:{line}: key `road.speed_kmh`"), got
        assert got == cli_error("simulate", bad, "--out", Path(tmp) / "cli")


def test_a_bad_override_is_refused_with_the_clis_message():
    with tempfile.TemporaryDirectory() as tmp:
        try:
            skyloop.load(RIDE, set={"road.clas": "B"})
        except skyloop.ScheduleError as e:
            got = str(e)
        else:
            raise AssertionError("an unknown key was accepted")
        assert "road.clas" in got and str(RIDE) in got, got
        assert got == cli_error("run", RIDE, "--set", "road.clas=B", "--out", Path(tmp) / "cli")


def test_simulate_gives_the_clis_summary_and_trace():
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        s = skyloop.load(RIDE, set=SHORT)
        assert s.cycles == 500
        r = skyloop.simulate(s, out=tmp / "py")
        # The CLI's simulate has no --set: it runs the resolved document.
        resolved = tmp / "resolved.toml"
        resolved.write_text(s.text)
        cli("simulate", resolved, "--out", tmp / "cli")
        want = json.loads((tmp / "cli/summary.json").read_text())
        assert r.summary["schedule"] == str(RIDE)
        assert {**r.summary, "schedule": None} == {**want, "schedule": None}
        assert r.summary["cycles"] == 500
        assert (tmp / "py/trace.csv").read_bytes() == (tmp / "cli/trace.csv").read_bytes()
        assert json.loads((tmp / "py/summary.json").read_text()) == r.summary


# The recording's fixed-point suffixes, their SI twins and the factor between them
# (io/src/proto.rs), longest first where one ends another.
SUFFIXES = [("_umps", "_mps", 1e-6), ("_uradps", "_radps", 1e-6), ("_mmps2", "_mps2", 1e-3),
            ("_mradps2", "_radps2", 1e-3), ("_mmps", "_mps", 1e-3), ("_um", "_m", 1e-6),
            ("_urad", "_rad", 1e-6), ("_ua", "_a", 1e-6), ("_ns", "_us", 1e-3)]
NOT_FINITE = -(2**31)


def si(name, raw):
    for suffix, twin, factor in SUFFIXES:
        if name.endswith(suffix):
            return name[: -len(suffix)] + twin, (math.nan if raw == NOT_FINITE else raw * factor)
    return name, raw


def same(a, b):
    return (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)) or a == b


def columns(table):
    """A table (DataFrame, dict of arrays or of lists) as lists, NaN for None."""
    return {k: [math.nan if x is None else x for x in table[k]] for k in table.keys()}


def test_a_lockstep_run_rides_as_the_clis_and_its_table_is_the_recording():
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    before = shm_files()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        r = skyloop.run(skyloop.load(RIDE, set=SHORT), mode="lockstep", transport="shm", out=tmp / "py", bin=BIN)
        cli("run", RIDE, "--mode", "lockstep", "--set", "duration_s=0.5", "--out", tmp / "cli")
        want = json.loads((tmp / "cli/summary.json").read_text())
        assert r.summary["mode"] == "lockstep" and r.summary["cycles"] == 500
        assert r.ride == want["ride"]
        assert r.dir == tmp / "py"

        table = columns(r.table("/plant/state"))
        assert len(table["cycle"]) == r.summary["cycles"]
        with open(r.dir / "run.mcap", "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            row = 0
            for _, _, message, proto in reader.iter_decoded_messages(topics=["/plant/state"]):
                assert same(table["time_s"][row], message.log_time / 1e9)
                for field in proto.DESCRIPTOR.fields:
                    raw = getattr(proto, field.name)
                    if not isinstance(raw, (int, float, bool)):  # a repeated field
                        for i, x in enumerate(raw):
                            name, value = si(field.name, x)
                            assert same(table[f"{name}[{i}]"][row], value), (row, name, i)
                    else:
                        name, value = si(field.name, raw)
                        assert name in table, name
                        assert same(table[name][row], value), (row, name)
                row += 1
        assert row == r.summary["cycles"]

        replayed = r.replay()
        assert replayed["equal"], replayed["differences"]
        assert replayed["summary"]["ride"] == r.ride

        pids = json.loads((r.dir / "pids.json").read_text())
        for pid in filter(None, pids.values()):
            assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text(), pid
    assert shm_files() <= before, shm_files() - before


def test_ctrl_c_stops_one_run_and_gives_python_its_handler_back():
    import signal
    import threading

    before = shm_files()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # Lockstep races through 0.5 s; realtime paces 20 s, long enough to be stopped.
        long = skyloop.load(RIDE, set={"duration_s": 20.0, "realtime.floor_s": 0.0})
        timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
        timer.start()
        try:
            stopped = skyloop.run(long, mode="realtime", out=tmp / "stopped", bin=BIN)
        finally:
            timer.cancel()
        assert stopped.summary["interrupted"] and stopped.summary["cycles"] < 20_000
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        after = skyloop.run(skyloop.load(RIDE, set=SHORT), mode="lockstep", out=tmp / "after", bin=BIN)
        assert not after.summary["interrupted"] and after.summary["cycles"] == 500
    assert shm_files() <= before, shm_files() - before


def test_a_suite_gives_the_clis_verdicts():
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        suite = tmp / "suite.toml"
        suite.write_text(f"""name = "py"
[[case]]
name = "holds"
schedule = "{RIDE}"
mode = "simulate"
duration_s = 0.5
[[case.expect]]
metric = "cycles"
min = 500
max = 500
[[case]]
name = "fails"
schedule = "{RIDE}"
mode = "simulate"
duration_s = 0.5
[[case.expect]]
metric = "ride.body_accel_wk_rms_mps2"
max = 0.001
why = "built to fail"
""")
        outcomes = skyloop.test(suite, out=tmp / "py")
        p = cli("test", suite, "--out", tmp / "cli", check=False)
        assert p.returncode == 1, p.stderr
        assert [(o["case"], o["passed"]) for o in outcomes] == [("holds", True), ("fails", False)]
        for o in outcomes:
            want = json.loads((tmp / "cli/py" / o["case"] / "verdicts.json").read_text())
            assert o["verdicts"] == want["verdicts"]
            assert Path(o["folder"]) == tmp / "py/py" / o["case"]


def test_a_run_without_the_binary_says_where_to_find_it():
    saved = os.environ.pop("SKYLOOP_BIN", None), os.environ["PATH"]
    os.environ["PATH"] = "/nonexistent"
    try:
        skyloop.run(skyloop.load(RIDE, set=SHORT), mode="lockstep", out="/nonexistent/out")
    except skyloop.RunError as e:
        assert "SKYLOOP_BIN" in str(e), e
    else:
        raise AssertionError("ran without a binary")
    finally:
        if saved[0] is not None:
            os.environ["SKYLOOP_BIN"] = saved[0]
        os.environ["PATH"] = saved[1]


if __name__ == "__main__":
    tests = [f for n, f in sorted(globals().items()) if n.startswith("test_")]
    for t in tests:
        t()
        print("ok", t.__name__)
    print(f"{len(tests)} passed")
