"""skyloop from Python: load a schedule, simulate or run it, read what it
recorded, replay it, and run suites, with the same checks and results as the
``skyloop`` command.

    import skyloop
    s = skyloop.load("schedules/ride_grade_b_80kmh.toml", set={"duration_s": 2.0})
    r = skyloop.run(s, mode="lockstep", out="out/py")
    print(r.ride["body_accel_wk_rms_mps2"], r.table("/plant/state")["roll_rad"][:5])

``run`` and ``test`` start the plant and controller processes from the
``skyloop`` binary: the one named by ``bin=``, else by ``SKYLOOP_BIN``, else
``skyloop`` on ``PATH``.
"""

import contextlib
import json
import os
import shutil
import signal
import threading
from pathlib import Path

from . import _skyloop
from ._skyloop import RunError, Schedule, ScheduleError

__all__ = ["load", "simulate", "run", "test", "Run", "Schedule", "ScheduleError", "RunError"]


def load(path, set=None):
    """The schedule at ``path`` with the keys in ``set`` overridden
    (``{"road.seed": 3}``, the CLI's ``--set road.seed=3``). Raises
    ``ScheduleError`` (a ``ValueError``) naming file:line and key, with the
    CLI's message."""
    return _skyloop.load(os.fspath(path), set)


def simulate(schedule, out=None):
    """Runs ``schedule`` in this process, as fast as possible, as
    ``skyloop simulate`` does. With ``out``, writes ``summary.json`` and
    ``trace.csv`` there. Records no MCAP: ``Run.table`` is for ``run``."""
    schedule = _schedule(schedule)
    out = None if out is None else os.fspath(out)
    summary = json.loads(_skyloop.simulate(schedule, out))
    return Run(summary, None if out is None else Path(out))


def run(schedule, mode=None, transport=None, out=None, bin=None):
    """Runs ``schedule`` as ``skyloop run`` does: the plant and the controller
    as two processes, started and watched by the supervisor. ``mode`` is
    ``"realtime"`` or ``"lockstep"``, ``transport`` ``"shm"`` or ``"can"``
    (default: the schedule's ``[run]``); ``out`` the run folder (default
    ``out/run/<name>``, as the CLI's). Raises ``RunError`` when a node fails.
    Ctrl-C stops the nodes as it does the CLI's run: the summary is still
    written, with ``interrupted`` true."""
    schedule = _schedule(schedule)
    _skyloop.use_node_exe(_node_exe(bin))
    with _signals_kept():
        summary, folder = _skyloop.run(schedule, mode, transport, None if out is None else os.fspath(out))
    return Run(json.loads(summary), Path(folder))


def test(paths, out, jobs=None, skip=(), bin=None):
    """Runs suites (a ``suite.toml``, a schedule, or a folder of them; one path
    or a list) as ``skyloop test`` does, each case in a folder under ``out``.
    Gives one dict per case: ``case``, ``suite``, ``passed``, ``error``,
    ``folder`` and ``verdicts``, the expectation table (``name``, ``metric``,
    ``measured``, ``bound``, ``pass``, ``failure``, ``why``)."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    _skyloop.use_node_exe(_node_exe(bin))
    with _signals_kept():
        text = _skyloop.test([os.fspath(p) for p in paths], os.fspath(out), jobs, list(skip))
    return json.loads(text)


class Run:
    """A finished run: its summary, its folder and what it recorded."""

    def __init__(self, summary, folder):
        self.summary = summary
        """``summary.json`` as a dict."""
        self.dir = folder
        """The run folder (a ``Path``); ``None`` for a simulation given no ``out``."""

    @property
    def ride(self):
        """The ride and handling figures (``summary["ride"]``)."""
        return self.summary.get("ride")

    def table(self, topic):
        """The messages of a recorded topic (``/plant/state``,
        ``/plant/sensors``, ``/controller/command``, ``/timing``,
        ``/plant/take_up``), one row a message, in SI units: a pandas
        ``DataFrame`` when pandas imports, else a dict of numpy arrays when
        numpy does, else a dict of lists. An array field gives one column per
        element (``wheel_m[0]``); a non-finite value is NaN (``None`` in lists)."""
        if self.dir is None or not (self.dir / "run.mcap").exists():
            raise RunError(f"{self.dir}: no run.mcap here; a simulation records none, a run with record.mode = \"off\" neither")
        columns = json.loads(_skyloop.table(os.fspath(self.dir / "run.mcap"), topic))["columns"]
        try:
            import numpy
        except ImportError:
            return columns
        arrays = {k: _array(numpy, v) for k, v in columns.items()}
        try:
            import pandas
        except ImportError:
            return arrays
        return pandas.DataFrame(arrays)

    def replay(self):
        """Replays the run offline from its decisions, as ``skyloop replay``
        does (writing nothing): ``{"equal": bool, "differences": [...],
        "summary": {...}}``, equal when the replay matches the run bit for bit."""
        if self.dir is None:
            raise RunError("a simulation given no out folder has nothing to replay")
        return json.loads(_skyloop.replay(os.fspath(self.dir)))

    def __repr__(self):
        return f"Run({self.summary.get('schedule')!r}, {self.summary.get('mode')}, {self.summary.get('cycles')} cycles)"


def _array(numpy, values):
    if any(v is None for v in values):
        return numpy.array([numpy.nan if v is None else v for v in values], dtype=float)
    return numpy.array(values)


@contextlib.contextmanager
def _signals_kept():
    """Python's own SIGINT and SIGTERM handlers back after a run, which takes
    them to stop its nodes cleanly."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in saved.items():
            if handler is not None:
                signal.signal(s, handler)


def _schedule(schedule):
    if isinstance(schedule, Schedule):
        return schedule
    return load(schedule)


def _node_exe(given):
    """The ``skyloop`` binary whose node subcommands a run spawns."""
    named = given or os.environ.get("SKYLOOP_BIN")
    where = "bin=" if given else "SKYLOOP_BIN"
    if named:
        path = Path(named)
        if not (path.is_file() and os.access(path, os.X_OK)):
            raise RunError(f"{where}: {path} is not an executable skyloop binary")
        return os.fspath(path.resolve())
    found = shutil.which("skyloop")
    if found is None:
        raise RunError(
            "skyloop.run needs the skyloop binary for its plant and controller processes: "
            "give bin=, set SKYLOOP_BIN, or put skyloop on PATH "
            "(cargo build --release -p skyloop-cli makes target/release/skyloop)"
        )
    return found
