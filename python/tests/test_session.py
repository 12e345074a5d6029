"""``skyloop.Session`` against independent references: the ``skyloop``
binary's ``simulate`` of the same schedule (its trace.csv and summary.json),
a schedule that holds from its start the value a session sets, and the
bounds of ``skyloop_controller::tune::TABLE`` as ``skyloop a2l`` writes them.

A lockstep session is held against the binary's ``run --mode lockstep``
of the same schedule: its recording, its summary and its replay.

The binary comes from ``SKYLOOP_BIN`` (default: the workspace's
``target/release/skyloop``). Every file goes to a temporary folder."""

import csv
import json
import math
import os
import subprocess
import tempfile
from pathlib import Path

import pytest

import skyloop

REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("SKYLOOP_BIN", REPO / "target/release/skyloop"))
RIDE = REPO / "schedules/ride_grade_b_80kmh.toml"
GAIN = "skyhook.c_sky_ns_per_m"
GAIN_KEY = "controller.skyhook.c_sky_ns_per_m"


def cli_simulate(schedule, folder):
    """The binary's ``simulate`` of ``schedule``: its summary and trace rows."""
    folder.mkdir(parents=True, exist_ok=True)
    resolved = folder / "resolved.toml"
    # The CLI's simulate has no --set: it runs the resolved document.
    resolved.write_text(schedule.text)
    subprocess.run([os.fspath(BIN), "simulate", os.fspath(resolved), "--out", os.fspath(folder)],
                   check=True, capture_output=True)
    summary = json.loads((folder / "summary.json").read_text())
    with open(folder / "trace.csv") as f:
        rows = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
    return summary, rows


def without_schedule(summary):
    return {k: v for k, v in summary.items() if k not in ("schedule", "calibrations")}


def test_a_session_that_only_steps_ends_where_the_clis_simulate_ends_bit_for_bit():
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        s = skyloop.load(RIDE, set={"duration_s": 3.0})
        want, _ = cli_simulate(s, tmp / "cli")
        with skyloop.Session(s, out=tmp / "py") as session:
            # One at a time, then in uneven strides: the stride changes nothing.
            for _ in range(1000):
                session.step(1)
            session.step(7)
            session.step(993)
            session.step(1000)
            assert session.remaining == 0
        got = session.run.summary
        assert got["cycles"] == 3000
        assert got["calibrations"] == []
        # Every ride figure equal as a float, and trace.csv equal byte for byte.
        assert without_schedule(got) == without_schedule(want)
        assert (tmp / "py/trace.csv").read_bytes() == (tmp / "cli/trace.csv").read_bytes()
        assert got == skyloop.simulate(s).summary | {"calibrations": []}


def test_get_reads_the_cycle_just_stepped_and_a_capture_every_cycle_stepped():
    with tempfile.TemporaryDirectory() as tmp:
        s = skyloop.load(RIDE, set={"duration_s": 0.6})
        _, rows = cli_simulate(s, Path(tmp) / "cli")
        with skyloop.Session(s) as session:
            session.step(123)
            # Cycle 122 is the 123rd: trace.csv's row 122.
            assert session.get("plant_state.cycle") == 122
            assert session.get("plant_state.roll_rad") == rows[122]["roll_rad"]
            assert session.get("plant_state.time_s") == rows[122]["time_s"]
            assert session.get("command.current_cmd_rl_a") == rows[122]["current_rl_a"]
            c = session.capture(["plant_state.roll_rad", "plant_state.tyre_force_fr_n"])
            session.step(400)
            assert list(c.cycles) == list(range(123, 523))
            assert list(c["plant_state.roll_rad"]) == [r["roll_rad"] for r in rows[123:523]]
            assert list(c["plant_state.tyre_force_fr_n"]) == [r["tyre_force_fr_n"] for r in rows[123:523]]
            assert len(c.table()) == 400
            # The A2L's every measurement and tunable reads.
            names = session.names()
            assert "plant_sensors.speed_mps" in names and GAIN in names
            assert all(isinstance(session.get(n), float) for n in names)


def test_until_stops_at_the_first_cycle_the_predicate_holds_and_says_when_it_never_does():
    with tempfile.TemporaryDirectory() as tmp:
        s = skyloop.load(RIDE, set={"duration_s": 0.5})
        _, rows = cli_simulate(s, Path(tmp) / "cli")
        first = next(k for k, r in enumerate(rows) if abs(r["roll_rad"]) > 1e-4)
        with skyloop.Session(s) as session:
            n = session.until(lambda s: abs(s.get("plant_state.roll_rad")) > 1e-4, max_cycles=500)
            assert (n, session.cycle) == (first + 1, first + 1)
            with pytest.raises(TimeoutError, match="stayed false for 10 cycles"):
                session.until(lambda s: False, max_cycles=10)
            assert session.cycle == first + 11


def test_a_tunable_set_before_the_first_cycle_rides_as_a_schedule_that_holds_it():
    with tempfile.TemporaryDirectory() as tmp:
        plain = skyloop.load(RIDE, set={"duration_s": 1.0})
        holding = skyloop.load(RIDE, set={"duration_s": 1.0, GAIN_KEY: 4000.0})
        want, _ = cli_simulate(holding, Path(tmp) / "cli")
        with skyloop.Session(plain) as session:
            assert session.get(GAIN) != 4000.0
            session.set(GAIN, 4000.0)
            assert session.get(GAIN) == 4000.0
            session.finish()
        assert without_schedule(session.run.summary) == without_schedule(want)


def test_a_tunable_set_at_cycle_2000_acts_from_there_and_is_kept_with_its_cycle():
    with tempfile.TemporaryDirectory() as tmp:
        s = skyloop.load(RIDE, set={"duration_s": 3.0})
        plain, rows = cli_simulate(s, Path(tmp) / "cli")
        with skyloop.Session(s, out=Path(tmp) / "py") as session:
            session.step(2000)
            was = session.get(GAIN)
            session.set(GAIN, 2 * was)
            session.finish()
        changes = [{"cycle": 2000, "parameter": GAIN, "old": was, "new": 2 * was}]
        assert session.changes == changes
        assert session.run.summary["calibrations"] == changes
        with open(Path(tmp) / "py/trace.csv") as f:
            tuned = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
        # Frame 2000 is the first processed with it; its command acts from step 2001.
        assert tuned[:2001] == rows[:2001]
        assert tuned[2001:] != rows[2001:]
        assert session.run.ride != plain["ride"]


def a2l(schedule, folder):
    """The binary's A2L of ``schedule``: measurement names, and each
    characteristic's (lower, upper) limits by name."""
    path = folder / "run.a2l"
    resolved = folder / "resolved.toml"
    resolved.write_text(schedule.text)
    subprocess.run([os.fspath(BIN), "a2l", "--out", os.fspath(path), os.fspath(resolved)],
                   check=True, capture_output=True)
    lines = path.read_text().splitlines()
    measurements, limits = [], {}
    for i, line in enumerate(lines):
        words = line.split()
        if words[:2] == ["/begin", "MEASUREMENT"]:
            measurements.append(words[2])
        elif words[:2] == ["/begin", "CHARACTERISTIC"]:
            value = lines[i + 1].split()
            limits[words[2]] = (float(value[-2]), float(value[-1]))
    return measurements, limits


def number(x):
    """``x`` as Rust prints an f64: no fraction where it has none."""
    return str(int(x)) if x == int(x) else repr(x)


def test_every_name_of_the_a2l_reads_and_every_tunable_is_held_to_its_a2l_limits():
    with tempfile.TemporaryDirectory() as tmp:
        s = skyloop.load(RIDE, set={"duration_s": 0.2})
        measurements, limits = a2l(s, Path(tmp))
        with skyloop.Session(s) as session:
            session.step(1)
            assert session.names() == measurements + list(limits)
            for name in measurements:
                assert isinstance(session.get(name), float), name
            for name, (lower, upper) in limits.items():
                for bad in (upper + abs(upper) + 1.0, lower - 1.0, math.inf):
                    within = f"within {number(lower)} to {number(upper)}"
                    with pytest.raises(ValueError, match=rf"^{name} = .* {within}"):
                        session.set(name, bad)
                session.set(name, upper)
                assert session.get(name) == upper
            assert {c["parameter"] for c in session.changes} <= set(limits)


def test_bad_names_values_and_steps_are_refused_naming_what_was_wrong():
    s = skyloop.load(RIDE, set={"duration_s": 0.2})
    session = skyloop.Session(s)
    with pytest.raises(skyloop.RunError, match="no cycle stepped yet"):
        session.get("plant_state.roll_rad")
    session.step(10)
    with pytest.raises(KeyError) as e:
        session.get("plant_state.rol_rad")
    assert isinstance(e.value, skyloop.UnknownName)
    assert str(e.value).startswith("no measurement or tunable `plant_state.rol_rad`")
    assert "did you mean plant_state.roll_rad" in str(e.value)
    with pytest.raises(skyloop.UnknownName, match="skyhook.c_sky_ns_per_m"):
        session.set("skyhook.c_sky", 1.0)
    with pytest.raises(ValueError, match=r"skyhook.c_sky_ns_per_m = 2000000 refused: .* within 0 to 1000000$"):
        session.set(GAIN, 2e6)
    with pytest.raises(ValueError, match="skyhook.c_sky_ns_per_m = NaN refused"):
        session.set(GAIN, math.nan)
    with pytest.raises(ValueError, match="0 or 1"):
        session.set("nnpid.balanced_roll", 0.5)
    with pytest.raises(ValueError, match="plant_state.roll_rad is a measurement"):
        session.set("plant_state.roll_rad", 0.0)
    assert session.changes == []
    with pytest.raises(skyloop.RunError, match="only 190 of the schedule's 200 cycles are left .* nothing was stepped"):
        session.step(1000)
    assert session.cycle == 10
    session.close()
    with pytest.raises(skyloop.RunError, match="the session is closed"):
        session.step(1)
    with pytest.raises(skyloop.RunError, match="the session is closed"):
        session.get("plant_state.roll_rad")
    with pytest.raises(ValueError, match='Session mode .realtime.: "simulate" or "lockstep"'):
        skyloop.Session(s, mode="realtime")


def test_the_passive_car_has_no_tunable_to_set():
    s = skyloop.load(RIDE, set={"duration_s": 0.1, "controller.law": "passive"})
    with skyloop.Session(s) as session:
        with pytest.raises(ValueError, match=r"^skyhook.c_sky_ns_per_m: the run's law \(passive\) has no such parameter"):
            session.set(GAIN, 1000.0)
        session.finish()
    assert session.changes == [] and session.run.summary["cycles"] == 100


def cli_lockstep(schedule, folder):
    """The binary's ``run --mode lockstep`` of ``schedule``: its ``Run``."""
    folder.mkdir(parents=True, exist_ok=True)
    resolved = folder.parent / f"{folder.name}.toml"
    resolved.write_text(schedule.text)
    subprocess.run([os.fspath(BIN), "run", os.fspath(resolved), "--mode", "lockstep", "--out", os.fspath(folder)],
                   check=True, capture_output=True)
    return skyloop.Run(json.loads((folder / "summary.json").read_text()), folder)


def shm_files():
    return set(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else set()


def in_use():
    """The /dev/shm files some live process has open or mapped."""
    used = set()
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/maps") as f:
                used |= {line.split("/dev/shm/", 1)[1].strip() for line in f if "/dev/shm/" in line}
            for fd in os.listdir(f"/proc/{pid}/fd"):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith("/dev/shm/"):
                    used.add(target[len("/dev/shm/"):])
        except OSError:
            pass
    return used


def left_behind(before):
    """The /dev/shm files made since ``before`` that no process uses and that
    stay: what a run that ended left. Other runs on the machine make and
    remove their own meanwhile; a second look a moment later tells theirs."""
    import time

    first = shm_files() - before - in_use()
    time.sleep(0.5)
    return first & shm_files() - in_use()


def gone(folder):
    """Whether the node processes a run folder names have ended."""
    pids = json.loads((folder / "pids.json").read_text())
    return all(not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text()
               for pid in filter(None, pids.values()))


def state(run):
    """``/plant/state`` of a run as exact bits, column by column."""
    table = run.table("/plant/state")
    return {c: [float(x).hex() for x in table[c]] for c in table.columns}


def test_a_lockstep_session_that_only_steps_records_what_the_clis_lockstep_run_records():
    before = shm_files()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        s = skyloop.load(RIDE, set={"duration_s": 3.0})
        want = cli_lockstep(s, tmp / "cli")
        with skyloop.Session(s, mode="lockstep", out=tmp / "py", bin=BIN) as session:
            roll = session.capture(["plant_state.roll_rad"])
            for _ in range(300):
                session.step(1)
            session.step(7)
            # Cycle 306 just ran: get reads what the recording has of it.
            seen = {n: session.get(n) for n in ("plant_state.cycle", "plant_state.roll_rad", "plant_state.tyre_force_fr_n")}
            session.step(1693)
            session.step(1000)
            assert session.remaining == 0
        got = session.run
        assert got.summary["mode"] == "lockstep" and got.summary["cycles"] == 3000
        assert got.summary.get("calibrations", []) == []
        assert got.ride == want.ride
        recorded = state(got)
        assert recorded == state(want)
        # The recording keeps micro-units; simulate's trace.csv every bit, and
        # the lockstep loop computes what the one-process loop does.
        table = got.table("/plant/state")
        _, rows = cli_simulate(s, tmp / "sim")
        assert seen == {"plant_state.cycle": 306, "plant_state.roll_rad": rows[306]["roll_rad"],
                        "plant_state.tyre_force_fr_n": rows[306]["tyre_force_fr_n"]}
        assert abs(seen["plant_state.roll_rad"] - table["roll_rad"][306]) <= 0.5e-6
        assert list(roll.cycles) == list(range(3000))
        assert list(roll["plant_state.roll_rad"]) == [r["roll_rad"] for r in rows]
        assert max(abs(roll["plant_state.roll_rad"] - table["roll_rad"])) <= 0.5e-6
        replayed = got.replay()
        assert replayed["equal"], replayed["differences"]
        assert gone(got.dir)
    assert not left_behind(before), left_behind(before)


def test_a_lockstep_session_that_sets_a_gain_at_cycle_2000_keeps_it_there_and_replays_it():
    before = shm_files()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        s = skyloop.load(RIDE, set={"duration_s": 3.0})
        plain = cli_lockstep(s, tmp / "cli")
        with skyloop.Session(s, mode="lockstep", out=tmp / "py", bin=BIN) as session:
            session.step(2000)
            was = session.get(GAIN)
            session.set(GAIN, 2 * was)
            assert session.get(GAIN) == 2 * was
            session.step(500)
        # close() ran the 500 cycles not stepped.
        got = session.run
        assert got.summary["cycles"] == 3000
        assert session.changes == [{"cycle": 2000, "parameter": GAIN, "old": was, "new": 2 * was}]
        [change] = got.summary["calibrations"]
        assert (change["frame_cycle"], change["parameter"], change["old"], change["new"]) == (2000, GAIN, was, 2 * was)
        replayed = got.replay()
        assert replayed["equal"], replayed["differences"]
        tuned, untuned = state(got), state(plain)
        # Frame 2000 is the first processed with it; its command acts from step 2001.
        assert {c: v[:2001] for c, v in tuned.items()} == {c: v[:2001] for c, v in untuned.items()}
        assert tuned["roll_rad"][2001:] != untuned["roll_rad"][2001:]
        assert got.ride != plain.ride
        assert gone(got.dir)
    assert not left_behind(before), left_behind(before)


def test_a_lockstep_session_refuses_as_simulate_does_and_leaves_nothing_behind():
    before = shm_files()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        s = skyloop.load(RIDE, set={"duration_s": 0.3})
        with pytest.raises(ZeroDivisionError):
            with skyloop.Session(s, mode="lockstep", out=tmp / "raised", bin=BIN) as session:
                session.step(10)
                1 / 0
        # The exception closed it: the run went to its end, its nodes are gone.
        assert session.run.summary["cycles"] == 300 and gone(tmp / "raised")
        assert not left_behind(before), left_behind(before)

        session = skyloop.Session(s, mode="lockstep", out=tmp / "bad", bin=BIN)
        with pytest.raises(skyloop.RunError, match="no cycle stepped yet"):
            session.get("plant_state.roll_rad")
        session.step(10)
        with pytest.raises(skyloop.UnknownName, match="did you mean plant_state.roll_rad"):
            session.get("plant_state.rol_rad")
        with pytest.raises(ValueError, match=r"skyhook.c_sky_ns_per_m = 2000000 refused: .* within 0 to 1000000$"):
            session.set(GAIN, 2e6)
        with pytest.raises(ValueError, match="plant_state.roll_rad is a measurement"):
            session.set("plant_state.roll_rad", 0.0)
        with pytest.raises(skyloop.RunError, match="only 290 of the schedule's 300 cycles are left .* nothing was stepped"):
            session.step(1000)
        assert session.changes == []
        run = session.close()
        assert run.summary.get("calibrations", []) == [] and gone(tmp / "bad")
        with pytest.raises(skyloop.RunError, match="the session is closed"):
            session.step(1)
        with pytest.raises(skyloop.RunError, match="the session is closed"):
            session.get("plant_state.roll_rad")
    assert not left_behind(before), left_behind(before)


def test_a_lockstep_session_whose_controller_dies_raises_naming_it():
    import signal

    before = shm_files()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        s = skyloop.load(RIDE, set={"duration_s": 1.0})
        with pytest.raises(skyloop.RunError, match="controller process"):
            with skyloop.Session(s, mode="lockstep", out=tmp / "dead", bin=BIN) as session:
                session.step(10)
                pid = json.loads((tmp / "dead/pids.json").read_text())["controller"]
                os.kill(pid, signal.SIGKILL)
                with pytest.raises(skyloop.RunError, match=rf"the controller process \(pid {pid}\) ended"):
                    session.step(100)
        # The with block's close says it again; the run's summary says what happened.
        assert json.loads((tmp / "dead/summary.json").read_text())["degraded"]
        assert gone(tmp / "dead")
    assert not left_behind(before), left_behind(before)


def test_ctrl_c_stops_a_lockstep_session_and_gives_python_its_handler_back():
    import signal
    import threading
    import time

    before = shm_files()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        s = skyloop.load(RIDE, set={"duration_s": 2.0})
        with pytest.raises(KeyboardInterrupt, match="stopped by a signal"):
            with skyloop.Session(s, mode="lockstep", out=tmp / "stopped", bin=BIN) as session:
                session.step(10)
                threading.Timer(0.1, os.kill, (os.getpid(), signal.SIGINT)).start()
                time.sleep(0.4)
                session.step(10)
        assert session.run.summary["interrupted"] and session.run.summary["cycles"] < 2000
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        assert gone(tmp / "stopped")
        # The stop was that run's, not the next one's.
        with skyloop.Session(skyloop.load(RIDE, set={"duration_s": 0.2}), mode="lockstep",
                             out=tmp / "after", bin=BIN) as after:
            after.step(200)
        assert not after.run.summary["interrupted"] and after.run.summary["cycles"] == 200
    assert not left_behind(before), left_behind(before)


def with_stimulus(folder, stimulus, duration_s):
    """The ride schedule with ``stimulus`` appended, written into ``folder``
    (its file names absolute), loaded ``duration_s`` long."""
    text = RIDE.read_text().replace('"../', f'"{RIDE.parent.parent}/') + "\n" + stimulus
    path = folder / "stimulus.toml"
    path.write_text(text)
    return skyloop.load(path, set={"duration_s": duration_s})


def gain_step(window, value):
    return f'[[stimulus]]\nkind = "step"\ntarget = "tunable.{GAIN}"\n{window}value = {value!r}\n'


def trace(folder):
    with open(folder / "trace.csv") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def test_a_tunable_stimulus_from_cycle_2000_rides_as_a_session_that_sets_it_there():
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        driven = with_stimulus(tmp, gain_step("start_cycle = 2000\n", 3000.0), 3.0)
        with skyloop.Session(driven, out=tmp / "driven") as a:
            a.step(2000)
            was = a.get(GAIN)
            a.step(1)
            # Frame 2000 was processed with it.
            assert (was, a.get(GAIN)) == (6000.0, 3000.0)
            a.finish()
        assert a.changes == []
        with skyloop.Session(skyloop.load(RIDE, set={"duration_s": 3.0}), out=tmp / "set") as b:
            b.step(2000)
            b.set(GAIN, 3000.0)
            b.finish()
        assert a.run.ride == b.run.ride
        assert trace(tmp / "driven") == trace(tmp / "set")
        cli, rows = cli_simulate(driven, tmp / "cli")
        assert cli["ride"] == a.run.ride and rows == trace(tmp / "driven")


def test_a_lockstep_session_that_sets_a_driven_gain_inside_its_window_rides_as_simulate_and_replays():
    # The stimulus holds 3000 N s/m over cycles 1000 to 2000; the 4500 set at
    # 1500 waits for the window's end, as the XCP slave's would.
    before = shm_files()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        driven = with_stimulus(tmp, gain_step("start_cycle = 1000\nend_cycle = 2000\n", 3000.0), 2.5)
        with skyloop.Session(driven, mode="lockstep", out=tmp / "held", bin=BIN) as held:
            held.step(1500)
            held.set(GAIN, 4500.0)
            assert held.get(GAIN) == 3000.0
            held.step(501)
            assert held.get(GAIN) == 4500.0
        got = held.run
        [change] = got.summary["calibrations"]
        assert (change["frame_cycle"], change["parameter"], change["new"]) == (1500, GAIN, 4500.0)
        replayed = got.replay()
        assert replayed["equal"], replayed["differences"]
        # By hand, in one process: the window's edges set as a session sets them.
        with skyloop.Session(skyloop.load(RIDE, set={"duration_s": 2.5})) as one:
            one.step(1000)
            one.set(GAIN, 3000.0)
            one.step(1000)
            one.set(GAIN, 4500.0)
            one.finish()
        assert got.ride == one.run.ride
        assert gone(got.dir)
    assert not left_behind(before), left_behind(before)
