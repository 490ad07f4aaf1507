"""Parameter sweeps: one test over many points, in this process, in local worker processes or on a Dask cluster.

Work is cut into **batches** of points (hundreds of runs per task for large sweeps, so the scheduler's overhead per
task stays small); a batch runs its points one after another with the lab function of the single-run command and
the very options that command would take, so a point's numbers
equal those of ``gshlab TEST`` with the same options **bit for bit**. Workers report the environment they computed
with (gshlab version, a hash of the kernel sources, jit backend, numba/numpy/Python versions, architecture); results
from a worker whose environment differs from this process's are refused (their points are recorded as errors).

A point that fails does not stop the sweep. Per point and model the outcome is one of

* ``ok`` — the run completed;
* ``limit`` — it stopped at a physical limit it detected (data valid up to there, as a single run: exit 0);
* ``failed`` — numerical failure (the partial data is kept, marked by its status);
* ``error`` — the point could not run (bad input such as e0 outside [e_d, e_i], or an exception; no data).

Points run the lab test itself (:meth:`gshlab.tests_lab.options.LabTest.lab_run`) with the options of the sweep and
the point's values, checked by the same declarations as a single run.

The long table carries the sweep keys first, then ``point`` (0-based index), the test's SPEC columns, the extra
columns, and ``status``. ``errors`` lists the points/models that failed or could not run, with the message.
"""
from __future__ import annotations

import contextlib
import io
import itertools
import math
import os
import platform
import socket
import sys
import time
from dataclasses import dataclass, field

from .. import __version__
from ..errors import InputError
from ..tests_lab.options import Option
from .grid import MAX_POINTS, Axis, KeyResolver, apply_point, build_axes, expand

MAX_BATCH = 250  # points per task when the batch size is automatic
ROW_PROBES = 64  # probe points whose rows are counted (evenly among them) for the estimate of the sweep's table
#: the sweep's own options (beside the test's): one declaration for the command line and the Python function
OWN_OPTIONS = {o.name: o for o in (
    Option("samples", "int", None, "number of random samples (crossed with the grid)", low=1, high=MAX_POINTS),
    Option("seed", "int", 0, "seed of the random samples", low=0, high=2**63 - 1),
    Option("jobs", "int", None, "worker processes (default: the number of cores, where the sweep is longer than "
           "starting them)", low=1, high=1024),
    Option("scheduler", "str", None, "run on Dask: tcp://HOST:PORT of a running scheduler, or 'local' for a "
           "LocalCluster of --jobs workers (needs Dask: pip install \".[dask]\" in gshlab's folder)",
           metavar="ADDRESS"),
    Option("batch", "int", None, "points per task (default: automatic, at most 250)", low=1, high=100_000),
    Option("progress", "bool", False, "a progress bar on stderr"),
    Option("audit", "bool", True, "estimate each run's left-out effects as a single run does (warnings in "
           "--summary); --no-audit skips it (the curves are the same, the sweep faster)",
           flag="--audit/--no-audit"),
    Option("numbers", "bool", True, "the headline numbers of every point and model in the summary, located on each "
           "run's solution as a single run's; off, the summary keeps status, cost and warnings (the tables are the "
           "same, the sweep about 1.5 times as fast)", flag="--numbers/--no-numbers"),
)}
TASKS_PER_WORKER = 4  # automatic batches aim at this many tasks per worker (load balance vs overhead)
STATUS_OK, STATUS_LIMIT, STATUS_FAILED, STATUS_ERROR = "ok", "limit", "failed", "error"
#: environment fields that must agree between the client and every worker for bit-for-bit results
ENV_MUST_MATCH = ("gshlab", "kernels", "backend", "numba", "numpy", "python", "machine")


# ---------------------------------------------------------------------------------------------- environment
_ENV_CACHE: dict = {}


def worker_environment() -> dict:
    """What this process computes with (cached per process)."""
    if not _ENV_CACHE:
        import numpy as np

        from .. import jit

        # the backend is the rule that chooses the kernels (gshlab.jit.mode): compiled and interpreted ones give the
        # same numbers bit for bit, so a worker that has switched and one that has not agree
        numba_version = (jit.installed_version("numba") or "-") if jit.mode() != "python" else "-"
        _ENV_CACHE.update({
            "gshlab": __version__, "kernels": jit.kernel_source_hash(), "backend": jit.mode(),
            "numba": numba_version, "numpy": np.__version__, "python": platform.python_version(),
            "machine": platform.machine(),
            "host": socket.gethostname(), "pid": os.getpid(),
        })
    return dict(_ENV_CACHE)


def environment_mismatch(mine: dict, theirs: dict) -> str | None:
    for k in ENV_MUST_MATCH:
        if mine.get(k) != theirs.get(k):
            return f"{k} {theirs.get(k)!r} on {theirs.get('host')} (this process: {mine.get(k)!r})"
    return None


# ---------------------------------------------------------------------------------------------- work units
@dataclass
class Batch:
    """A task: the test, the options of the sweep, the axes and a slice of the points (all picklable: the test goes
    by its name)."""

    test: str
    base_args: dict  # the options as given (command-line text or Python values, see ``source``)
    axes: list
    points: list  # [(index, values tuple)]
    audit: bool = True  # the lab's post-run estimate of left-out effects (warnings); the curves do not depend on it
    source: str = "api"
    command: str = ""
    numbers: bool = True  # each run's headline numbers in its summary row (the tables do not depend on it)


@dataclass
class PointOutcome:
    index: int
    #: the point's table (all models) as columns, name -> array in the table's order (tables are made once per
    #: batch, by :func:`pack`); None for an error
    columns: dict | None = None
    summary: list = field(default_factory=list)  # one dict per model
    errors: list = field(default_factory=list)  # dicts: model, status, reason, message
    cycles: object = None  # per-cycle metrics (cyclic)
    run: object = None  # the lab run, until its table and summary are made (finish_points)
    models: str = ""  # the point's models as given (its error rows name them)


@dataclass
class Packed:
    """The outcomes of consecutive points in a few objects (cheap to send, hold and join): tables with a ``point``
    column in front, summary and error rows carrying their ``point``."""

    first: int
    #: the points' long table: its columns (name -> array) where every point has the same ones (the usual case: a
    #: worker then needs no pandas, and :func:`assemble` joins arrays), else a DataFrame
    frame: object = None
    summary: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    cycles: object = None
    seconds: float = 0.0  # time spent computing these points (in the process that ran them)


def pack(outcomes: list, seconds: float = 0.0) -> Packed:
    import numpy as np

    from ..tests_lab.common import Labels

    def joined(pairs):
        pairs = [(i, f) for i, f in pairs if f is not None and len(f)]
        if not pairs:
            return None
        import pandas as pd

        df = pd.concat([f for _, f in pairs], ignore_index=True, sort=False)
        df.insert(0, "point", np.repeat(np.array([i for i, _ in pairs], dtype=np.int64), [len(f) for _, f in pairs]))
        return df

    def joined_columns(pairs):
        """The points' tables as one: their columns concatenated (every point has the same columns in the same
        order: the usual case; a column of labels, gshlab.tests_lab.common.Labels, made one array), else a DataFrame
        through pandas' concat of the points' DataFrames (the union of the columns, NaN where a point has none: as
        ever)."""
        pairs = [(i, c) for i, c in pairs if c is not None and len(c["model"])]
        if not pairs:
            return None
        names = list(pairs[0][1])
        if any(list(c) != names for _, c in pairs[1:]):
            import pandas as pd

            return joined([(i, pd.DataFrame(_arrays(c))) for i, c in pairs])
        rows = [len(c["model"]) for _, c in pairs]
        data = {"point": np.repeat(np.array([i for i, _ in pairs], dtype=np.int64), rows)}
        for name in names:
            parts = [c[name] for _, c in pairs]
            if all(isinstance(x, Labels) for x in parts):
                data[name] = Labels.joined(parts).array()
            else:
                data[name] = np.concatenate([x.array() if isinstance(x, Labels) else x for x in parts])
        return data

    return Packed(first=outcomes[0].index if outcomes else 0,
                  frame=joined_columns([(o.index, o.columns) for o in outcomes]),
                  summary=[dict(row, point=o.index) for o in outcomes for row in o.summary],
                  errors=[dict(row, point=o.index) for o in outcomes for row in o.errors],
                  cycles=joined([(o.index, o.cycles) for o in outcomes]), seconds=seconds)


def _test(name: str):
    from ..tests_lab.catalog import SWEEPABLE, get_test

    return get_test(name, SWEEPABLE)


def run_batch(batch: Batch) -> dict:
    """Run the points of one batch (in whatever process this is); never raises for a point."""
    from ..tests_lab.common import reusing_built

    with reusing_built():
        packed = run_points(batch)
    return {"env": worker_environment(), "packed": packed}


class _Discard(io.TextIOBase):
    """Where a point's stderr goes: the lab's warnings are collected per run (the summary's column), not printed."""

    def write(self, s: str) -> int:
        return len(s)


def run_points(batch: Batch, progress=None) -> Packed:
    """The points of ``batch``, one after another, packed (``progress``: updated after each point). Their tables
    and summaries are made once every point has run (:func:`finish_points`)."""
    from .. import jit
    from ..tests_lab.common import audit_disabled, numbers_unneeded

    test = _test(batch.test)
    command = batch.command or f"gshlab sweep {test.name}"
    t0 = time.perf_counter()
    outcomes = []
    # the kernel cache's notices are printed (they are about this process, not a point)
    with jit.messages_to(sys.stderr), contextlib.redirect_stderr(_Discard()), _without_cyclic_gc(), \
            (contextlib.nullcontext() if batch.audit else audit_disabled()), \
            (contextlib.nullcontext() if batch.numbers else numbers_unneeded()):
        for k, (index, values) in enumerate(batch.points):
            spent = jit.interpreted_seconds()
            outcomes.append(run_point(batch, index, values, test, command))
            if k == 0 and not jit.active():  # the rest of the batch is known work: switch now where it would
                jit.expect((jit.interpreted_seconds() - spent) * (len(batch.points) - 1))
            if progress is not None:
                progress.update(1)
    finish_points(test, outcomes, batch.numbers)
    return pack(outcomes, time.perf_counter() - t0)


@contextlib.contextmanager
def _without_cyclic_gc():
    """Python's cycle collector off while a batch's points run (each of its full passes walks every object of the
    process, numpy's and pandas' included: 2-3 % of a sweep's time; the points make next to no cycles: 10 objects
    collected over 2000 points), on again after (as it was)."""
    import gc

    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def run_point(batch: Batch, index: int, values: tuple, test, command: str) -> PointOutcome:
    """Run one point of ``batch`` (its lab test ``test``, the run's ``command``), inside :func:`run_points`' context
    (the run's stderr discarded, the audit on or off as the batch says): its outcome with the run, or its error."""
    out = PointOutcome(index)
    args = apply_point(batch.base_args, batch.axes, values)
    out.models = _models_text(args)
    try:
        out.run = test.lab_run(args, batch.source, command)
    except Exception as e:  # noqa: BLE001 - a point's failure is data, not the end of the sweep
        out.errors.append(_error_row(out.models, e))
    return out


def _error_row(models: str, e: Exception) -> dict:
    """A point that could not run: bad input (the message as the single run says it) or an exception."""
    if isinstance(e, InputError):
        return {"model": models, "status": STATUS_ERROR, "reason": "bad_input", "message": " ".join(str(e).split())}
    return {"model": models, "status": STATUS_ERROR, "reason": "exception",
            "message": f"{type(e).__name__}: {' '.join(str(e).split())}"}


def finish_points(test, outcomes: list, numbers: bool = True) -> None:
    """The tables and summary rows of the points that ran (their runs then let go): the axisymmetric columns of all
    their runs at once (gshlab.tensor.axisym_columns, element by element: each run's the same as its own);
    ``numbers``: the headline numbers in the summary rows."""
    import numpy as np

    from ..tensor import axisym_columns

    ran = [o for o in outcomes if o.run is not None]
    results = [r for o in ran if hasattr(o.run, "columns") for r in o.run.results]
    shared = {}
    if results:
        try:
            cols = axisym_columns(np.concatenate([r.stress for r in results]),
                                  np.concatenate([r.strain for r in results]))
        except Exception:  # noqa: BLE001 - each point then makes its own (and reports its own failure)
            cols = None
        if cols is not None:
            ends = np.cumsum([len(r.t) for r in results])
            for r, b in zip(results, ends):
                shared[id(r)] = {c: v[b - len(r.t):b] for c, v in cols.items()}
    for o in ran:
        run, o.run = o.run, None
        _finish(test, o, run, [shared.get(id(r)) for r in run.results] if hasattr(run, "columns") else None, numbers)


def _curve_of(run, r, k: int, numeric: dict, labels, starts: tuple):
    """What the headline numbers of the point's k-th run ``r`` are read from: the run itself where it kept its
    solution (located on it: gshlab.tests_lab.metrics), else its rows of the point's table (``labels``: the models
    of the rows where two runs share a label, else None and the runs' rows are the slices at ``starts``)."""
    if getattr(run, "numbers", None) and getattr(r, "solution", None) is not None:
        return r
    if labels is not None:
        rows = labels == r.model.label
        return {c: v[rows] for c, v in numeric.items()}
    if len(run.results) == 1:
        return numeric
    return {c: v[starts[k]:starts[k + 1]] for c, v in numeric.items()}


def _finish(test, out: PointOutcome, run, axisym: list | None, numbers: bool = True) -> None:
    """A point's table (``axisym``: its runs' axisymmetric columns, None where not made) and summary rows (with the
    headline numbers where ``numbers``)."""
    from ..tests_lab.common import Labels

    try:
        if axisym is None:
            table = {c: v.to_numpy() for c, v in run.frame().items()}
        else:
            table = run.columns(None if any(a is None for a in axisym) else axisym)
    except Exception as e:  # noqa: BLE001 - as a point that could not run
        out.errors.append(_error_row(out.models, e))
        return
    status = {}
    for name, s in getattr(run, "stopped", []):
        status[name] = (STATUS_LIMIT if s.kind == "limit" else STATUS_FAILED, s.reason, s.message)
        if s.kind != "limit":
            out.errors.append({"model": name, "status": STATUS_FAILED, "reason": s.reason, "message": s.message})
    models = table["model"]
    if not isinstance(models, Labels):  # a run without LabRun.columns (envelope probes): one label per row
        models = Labels(tuple(models), (1,) * len(models))
    # each model's rows: consecutive, in the order of the results (a slice; a mask where two runs share a label)
    numeric = {c: v for c, v in table.items() if not isinstance(v, Labels) and c != "model"}
    starts = (0, *itertools.accumulate(models.counts))
    by_slice = len(models.values) == len(run.results) == len(set(models.values))
    labels = None if by_slice else models.array()
    table["status"] = Labels(tuple(status.get(name, (STATUS_OK,))[0] for name in models.values), models.counts)
    out.columns = table
    for k, r in enumerate(run.results):
        name = r.model.label
        st, reason, _ = status.get(name, (STATUS_OK, "", ""))
        row = {"model": name, "status": st, "reason": reason}
        if numbers:
            row.update(test.headline(_curve_of(run, r, k, numeric, labels, starts)))
        stats = getattr(r, "stats", None)
        if stats is not None:
            row.update(steps=stats.steps, rhs_evals=stats.rhs_evals, error_estimate=stats.error_estimate,
                       seconds=stats.seconds)
        row["warnings"] = " | ".join(getattr(r, "warnings", ()))
        out.summary.append(row)
    if "table" in test.tables:
        import pandas as pd

        out.cycles = test.tables["table"][1](pd.DataFrame(_arrays(table)), run)


def _arrays(columns: dict) -> dict:
    """A point's columns with its labels made arrays (gshlab.tests_lab.common.Labels)."""
    from ..tests_lab.common import Labels

    return {c: v.array() if isinstance(v, Labels) else v for c, v in columns.items()}


def _models_text(args: dict) -> str:
    m = args.get("model")
    return m if isinstance(m, str) else ",".join(str(x) for x in (m or ()))


# ---------------------------------------------------------------------------------------------- progress
class Progress:
    """A plain progress bar on stderr: redrawn in place on a terminal, a line per 10 % otherwise."""

    def __init__(self, total: int, runs_per_point: int, enabled: bool = True, stream=None, label="sweep"):
        self.total, self.rpp, self.enabled, self.label = total, runs_per_point, enabled, label
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = 0
        self.t0 = time.perf_counter()
        self._last_draw = 0.0
        self._last_decile = -1

    def update(self, n: int) -> None:
        self.done += n
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty:
            if now - self._last_draw > 0.1 or self.done >= self.total:
                self._last_draw = now
                self.stream.write("\r" + self.line(now))
                self.stream.flush()
        else:
            decile = int(10 * self.done / max(self.total, 1))
            if decile > self._last_decile:
                self._last_decile = decile
                self.stream.write(self.line(now) + "\n")
                self.stream.flush()

    def line(self, now: float) -> str:
        frac = self.done / max(self.total, 1)
        width = 30
        bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
        dt = max(now - self.t0, 1e-9)
        rate = self.done * self.rpp / dt
        eta = (self.total - self.done) * dt / self.done if self.done else float("nan")
        eta_txt = _fmt_seconds(eta) if math.isfinite(eta) else "?"
        return (f"{self.label} [{bar}] {self.done}/{self.total} points {100 * frac:3.0f}%  "
                f"{rate:7.1f} runs/s  ETA {eta_txt}")

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _fmt_seconds(s: float) -> str:
    if s < 60:
        return f"{s:4.1f}s"
    m, s = divmod(int(round(s)), 60)
    if m < 60:
        return f"{m}m{s:02d}s"
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m"


# ---------------------------------------------------------------------------------------------- executors
def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def batch_size(n_points: int, workers: int, requested: int | None) -> int:
    if requested is not None:
        return requested
    return max(1, min(MAX_BATCH, math.ceil(n_points / (TASKS_PER_WORKER * max(workers, 1)))))


def _error_pack(batch: Batch, message: str) -> Packed:
    return pack([PointOutcome(i, errors=[{"model": _models_text(batch.base_args), "status": STATUS_ERROR,
                                          "reason": "worker", "message": message}]) for i, _ in batch.points])


def _accept(result: dict, batch: Batch, mine: dict) -> Packed:
    bad = environment_mismatch(mine, result["env"])
    if bad:
        return _error_pack(batch, f"refused: the worker computes with a different environment: {bad}")
    return result["packed"]


def execute_in_process(batches, progress) -> tuple[list, list]:
    from ..tests_lab.common import reusing_built

    with reusing_built():
        packs = [run_points(b, progress) for b in batches]
    return packs, [worker_environment()]


# ---------------------------------------------------------------------------------------------- local processes
#: what starting the local worker processes costs before they return anything, in seconds: each imports numpy,
#: gshlab and numba and loads its kernels (1.2-1.6 s on the project's 2-core machine). A sweep left to its default
#: jobs (the cores) whose points after the first would take less than this, at the first one's pace, runs here.
WORKERS_START_SECONDS = 1.5
#: a batch whose worker process dies is run again in a fresh worker, at most this many times in all
MAX_ATTEMPTS = 3
#: how often a worker looks whether its parent (the sweep) is still there, and shows it is alive, in seconds
WATCHDOG_SECONDS = 0.5
#: a worker that has shown no sign of life for this long (seconds of the sweep's own running time: stopped with
#: SIGSTOP, a frozen machine) is killed and replaced; its batch runs again, as a dead worker's does
HEARTBEAT_TIMEOUT = 30.0


def _die_with_parent(parent: int, beat=None) -> None:
    """In a worker: end when the sweep's process ends, whatever ends it (even SIGKILL, which it cannot catch).
    Linux delivers SIGKILL at the parent's death (``PR_SET_PDEATHSIG``); everywhere a watchdog thread polls the
    parent's pid, and writes the time into ``beat`` (shared memory) to show the sweep that this worker lives: a
    stopped worker writes nothing. Ctrl-C is left to the sweep: the terminal sends it to the whole process group,
    and the sweep then stops its workers itself."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before the line above
        os._exit(1)

    def watch():
        while os.getppid() == parent:
            if beat is not None:
                beat.value = time.monotonic()
            time.sleep(WATCHDOG_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, name="gshlab-parent-watchdog", daemon=True).start()


def _worker(conn, parent: int, beat=None) -> None:
    """A local worker process: batches in, results out, one at a time, until told to stop or the sweep is gone."""
    _die_with_parent(parent, beat)
    while True:
        try:
            batch = conn.recv()
        except (EOFError, OSError):
            return
        if batch is None:  # retired: nothing is left to write, so the interpreter's teardown (0.3 s with numba's
            # libraries loaded, which the sweep waits for) is skipped
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)
        try:
            reply = ("ok", run_batch(batch))
        except Exception as e:  # noqa: BLE001 - reported as the batch's error rows
            reply = ("error", f"{type(e).__name__}: {' '.join(str(e).split())}")
        try:
            conn.send(reply)
        except (EOFError, OSError):
            return
        except Exception as e:  # noqa: BLE001 - e.g. a result that does not pickle
            conn.send(("error", f"{type(e).__name__}: {' '.join(str(e).split())}"))


class _Workers:
    """Worker processes (spawned: safe beside threads; the same code, and the kernel cache through the environment)
    with one batch each at a time, so that the batch of a worker that dies is known and can be run again."""

    def __init__(self):
        import multiprocessing

        self.ctx = multiprocessing.get_context("spawn")
        self.procs: list = []  # every process started, for close()
        self.jobs: dict = {}  # connection of a live worker -> its (batch, attempt), or None when idle

    def start(self) -> None:
        mine, theirs = self.ctx.Pipe()
        beat = self.ctx.Value("d", time.monotonic(), lock=False)
        proc = self.ctx.Process(target=_worker, args=(theirs, os.getpid(), beat), daemon=True,
                                name="gshlab-sweep-worker")
        proc.start()
        theirs.close()
        mine.proc = proc
        mine.beat, mine.alive_at = beat, (beat.value, time.monotonic())
        self.procs.append(proc)
        self.jobs[mine] = None

    def give(self, conn, job) -> None:
        """Send a (batch, attempt); if the worker is gone, its end shows in :meth:`wait` with the job still on it."""
        self.jobs[conn] = job
        with contextlib.suppress(OSError, EOFError):
            conn.send(job[0])

    def retire(self, conn) -> None:
        with contextlib.suppress(OSError, EOFError):
            conn.send(None)
        self.drop(conn)

    def drop(self, conn):
        """Forget a worker; its process and the job it had."""
        job = self.jobs.pop(conn)
        with contextlib.suppress(OSError):
            conn.close()
        return conn.proc, job

    def wait(self) -> tuple[list, list]:
        """(workers with a message, workers whose process ended without one — or that showed no sign of life for
        HEARTBEAT_TIMEOUT seconds of this process's running time: those are killed first)."""
        from multiprocessing.connection import wait

        by_sentinel = {c.proc.sentinel: c for c in self.jobs}
        while True:
            before = time.monotonic()
            ready = wait(list(self.jobs) + list(by_sentinel), timeout=WATCHDOG_SECONDS)
            frozen = self.frozen(ready, before, time.monotonic())
            for c in frozen:
                c.frozen = True
                c.proc.kill()  # a stopped process dies of SIGKILL too
            if ready or frozen:
                break
        talking = [r for r in ready if r in self.jobs]
        ended = [by_sentinel[r] for r in ready if r in by_sentinel and by_sentinel[r] not in talking]
        return talking, ended + [c for c in frozen if c not in ended and c not in talking]

    def frozen(self, ready, before: float, now: float) -> list:
        """The workers whose heartbeat has not moved for HEARTBEAT_TIMEOUT seconds of this process's own time: a
        wait that took far longer than asked (this process was stopped itself, Ctrl-C's sibling Ctrl-Z stops the
        whole process group) renews every worker's time instead of judging it."""
        starved = now - before > 4 * WATCHDOG_SECONDS + 1.0
        out = []
        for c in self.jobs:
            value, since = c.alive_at
            if c.beat.value != value or starved:
                c.alive_at = (c.beat.value, now)
            elif now - since > HEARTBEAT_TIMEOUT and c not in ready:
                out.append(c)
        return out

    def close(self, timeout: float = 5.0) -> None:
        """Stop every worker: ask, then terminate, then kill, and wait for each: no process of the sweep is left."""
        for conn in list(self.jobs):
            self.retire(conn)
        deadline = time.monotonic() + timeout
        for proc in self.procs:
            proc.join(max(deadline - time.monotonic(), 0.0))
        for stop in ("terminate", "kill"):
            alive = [p for p in self.procs if p.is_alive()]
            for proc in alive:
                getattr(proc, stop)()
            for proc in alive:
                proc.join(1.0)


def execute_local(batches, jobs: int, progress) -> tuple[list, list]:
    """Local worker processes, at most ``jobs``. A worker that dies (killed, out of memory) or shows no sign of life
    for :data:`HEARTBEAT_TIMEOUT` seconds (stopped, frozen: it is killed) loses only its batch, which runs again in a
    fresh worker, :data:`MAX_ATTEMPTS` times in all, before its points become ``error``; if
    workers die again and again with nothing coming back, the remaining batches become ``error``. Every worker is
    stopped however this returns or raises (Ctrl-C, a stop signal), and dies with this process if it is killed."""
    from collections import deque

    mine = worker_environment()
    todo = deque((b, 1) for b in batches)
    packs, envs = [], {}
    losses = 0  # workers that died since a batch last came back
    pool = _Workers()

    def finish(job, packed):
        packs.append(packed)
        progress.update(len(job[0].points))

    try:
        for _ in range(min(jobs, len(todo))):
            pool.start()
        while pool.jobs:
            for conn in [c for c, job in pool.jobs.items() if job is None]:
                if todo:
                    pool.give(conn, todo.popleft())
                else:
                    pool.retire(conn)
            if not pool.jobs:
                break
            talking, ended = pool.wait()
            for conn in talking:
                try:
                    kind, payload = conn.recv()
                except (EOFError, OSError):
                    ended.append(conn)
                    continue
                job, pool.jobs[conn], losses = pool.jobs[conn], None, 0
                if kind == "ok":
                    envs[payload["env"]["pid"]] = payload["env"]
                    finish(job, _accept(payload, job[0], mine))
                else:
                    finish(job, _error_pack(job[0], f"worker process failed: {payload}"))
            for conn in ended:
                proc, job = pool.drop(conn)
                proc.join(1.0)
                losses += 1
                why = (f"no sign of life for {HEARTBEAT_TIMEOUT:g} s: killed" if getattr(conn, "frozen", False)
                       else f"exit code {proc.exitcode}")
                if job is not None and job[1] < MAX_ATTEMPTS:
                    todo.appendleft((job[0], job[1] + 1))
                elif job is not None:
                    finish(job, _error_pack(job[0], f"worker process died running this batch ({why}), "
                                                    f"{MAX_ATTEMPTS} times: given up"))
                if losses > max(2 * jobs, MAX_ATTEMPTS):  # nothing comes back: give up on the rest
                    while todo:
                        job = todo.popleft()
                        finish(job, _error_pack(job[0], f"worker processes keep dying ({why})"))
            while todo and len(pool.jobs) < jobs:
                pool.start()
    finally:
        pool.close()
    return packs, list(envs.values())


def execute_dask(batches, scheduler: str, jobs: int, progress) -> tuple[list, list]:
    """A Dask cluster: ``tcp://HOST:PORT`` of a running scheduler, or ``local`` for a LocalCluster of ``jobs``
    single-threaded worker processes started (and stopped) here."""
    try:
        import logging

        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise InputError("--scheduler needs Dask (dask.distributed): pip install \".[dask]\" in gshlab's folder, as "
                         "the README installs it, or pip install \"dask[distributed]\"") from None
    mine = worker_environment()
    cluster = None
    try:
        if scheduler == "local":
            import dask

            # the workers' statistical profiler interrupts these Python-heavy tasks every 10 ms: off (README)
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None,
                                       silence_logs=logging.ERROR)
            client = Client(cluster)
        else:
            try:
                client = Client(scheduler, timeout="15s")
            except (OSError, TimeoutError, ValueError, TypeError) as e:  # unreachable, or not an address at all
                raise InputError(f"cannot reach the Dask scheduler at {scheduler}: {' '.join(str(e).split())} "
                                 "(give tcp://HOST:PORT, or local)") from None
        with client:
            try:
                envs = client.run(worker_environment)
            except Exception as e:  # noqa: BLE001 - e.g. gshlab not importable on a worker
                raise InputError(f"the Dask workers cannot run gshlab ({type(e).__name__}: {e}); install the same "
                                 f"gshlab version on every worker") from None
            if not envs:
                raise InputError(f"the Dask cluster at {scheduler} has no workers")
            for env in envs.values():
                bad = environment_mismatch(mine, env)
                if bad:
                    raise InputError(f"a Dask worker computes with a different environment: {bad}; results would "
                                     "not match single runs bit for bit")
            futures = [client.submit(run_batch, b, pure=False) for b in batches]
            index = {f.key: b for f, b in zip(futures, batches)}
            packs = []
            for fut in as_completed(futures):
                b = index[fut.key]
                try:
                    res = fut.result()
                except Exception as e:  # noqa: BLE001
                    packs.append(_error_pack(b, f"Dask task failed: {type(e).__name__}: {e}"))
                else:
                    packs.append(_accept(res, b, mine))
                progress.update(len(b.points))
                fut.release()
            return packs, list(envs.values())
    finally:
        if cluster is not None:
            cluster.close()


# ---------------------------------------------------------------------------------------------- the sweep
@dataclass
class SweepResult:
    """The outputs of a sweep: ``frame`` (long table), ``summary`` (one row per point and model), ``errors``,
    ``cycles`` (cyclic: per-cycle metrics of every point) and ``metadata``."""

    frame: object
    summary: object
    errors: object
    cycles: object
    metadata: dict
    axes: list

    @property
    def keys(self) -> list[str]:
        return [a.key for a in self.axes]


def prepare(test: str, options: dict, grid=(), random=(), samples=None, seed=0, source="api"):
    """(test, the sweep's options, axes, points, models): every option and every swept value checked before anything
    runs — each value of each key once (with the other keys at the first point), models built from it."""
    from ..models.registry import MODELS
    from ..tests_lab.common import build_models, parse_models

    lab = _test(test)
    model_option = lab.option("model")
    chosen = options.get("model") or model_option.default
    chosen = model_option.parse(chosen, source) if source == "cli" else model_option.check(chosen, source)
    models = list(MODELS) if chosen == ("all",) else parse_models(chosen)
    axes = build_axes(KeyResolver(lab, models), grid, random, samples)
    points = expand(axes, samples, seed)
    counts = []
    probes = _probe_points(axes, points)
    counted = set(range(0, len(probes), max(1, len(probes) // ROW_PROBES)))
    for k, values in enumerate(probes):
        bound = lab.bind(apply_point(options, axes, values), source)
        build_models(dict(bound, model=tuple(models)), None)
        if k in counted:
            counts.append(_rows_of(lab, bound))
    check_sweep_rows(counts, len(points), bound, source)
    return lab, dict(options), axes, points, models


def _rows_of(lab, bound: dict):
    """(rows, bytes) one point makes — its run checked to the last detail, not run — or None for a probe test and
    for a point that cannot run (a start its model refuses: that point's error, as it runs, not the sweep's)."""
    from ..tests_lab.common import RowCount, counting_rows

    if "max_rows" not in bound:
        return None
    with counting_rows():
        try:
            lab.run(bound, "rows")
        except RowCount as c:
            return c.rows, c.bytes
        except InputError:
            return None
    return None


def check_sweep_rows(counts: list, n_points: int, bound: dict, source: str) -> None:
    """The sweep's long table estimated before anything runs — the mean rows and bytes of the probe points (the
    first and last point, each value of each key) times the points — and refused beyond ``max_rows``."""
    counts = [c for c in counts if c is not None]
    if not counts:
        return
    rows = n_points * sum(c[0] for c in counts) / len(counts)
    mem = n_points * sum(c[1] for c in counts) / len(counts)
    cap = bound["max_rows"]
    if rows > cap:
        raise InputError(f"the sweep would make about {rows:.3g} output rows ({n_points} points; about "
                         f"{mem / 1e9:.3g} GB of memory), more than the {cap:.3g} allowed: fewer points or output "
                         f"points, or raise {'--max-rows' if source == 'cli' else 'max_rows'}")


def _probe_points(axes: list, points: list) -> list:
    """The first and the last point, and the first point with each value of each key (a random key: its bounds)."""
    probes = {points[0]: None, points[-1]: None}
    for j, a in enumerate(axes):
        if a.is_random:
            values = (int(a.low), int(a.high)) if a.integer else (a.low, a.high)
        else:
            values = a.values
        for v in values:
            probes[points[0][:j] + (v,) + points[0][j + 1:]] = None
    return list(probes)


def run_sweep(test: str, options: dict, grid=(), random=(), samples=None, seed=0, jobs=None, scheduler=None,
              batch=None, progress=False, command=None, audit=True, source="api", numbers=True) -> SweepResult:
    """Run ``test`` over the points. ``options`` are the test's options, and ``samples`` … ``numbers`` the sweep's own
    (:data:`OWN_OPTIONS`): command-line text with ``source='cli'``, Python values otherwise (see :func:`sweep` for
    the Python-friendly entry point)."""
    own = dict(samples=samples, seed=seed, jobs=jobs, scheduler=scheduler, batch=batch, progress=progress,
               audit=audit, numbers=numbers)
    samples, seed, jobs, scheduler, batch, progress, audit, numbers = (
        OWN_OPTIONS[k].default if v is None else OWN_OPTIONS[k].parse(v, source) if source == "cli"
        else OWN_OPTIONS[k].check(v, source) for k, v in own.items())
    lab, base, axes, points, models = prepare(test, dict(options), grid, random, samples, seed, source)
    n_models = len(models)
    cores = jobs is None  # the default: the cores, where the sweep's work pays for starting them
    jobs = default_jobs() if jobs is None else jobs
    command = command or f"gshlab sweep {test}"
    size = batch_size(len(points), jobs, batch)

    def make(pts):
        return Batch(lab.name, base, axes, pts, audit, source, command, numbers)

    batches = [make([(i, points[i]) for i in range(k, min(k + size, len(points)))])
               for k in range(0, len(points), size)]
    bar = Progress(len(points), n_models, enabled=progress)
    t0 = time.perf_counter()
    try:
        if scheduler:
            where = f"dask {scheduler}"
            packs, envs = execute_dask(batches, scheduler, jobs, bar)
        elif jobs == 1 or len(batches) == 1:
            where = "this process"
            packs, envs = execute_in_process(batches, bar)
        else:
            where = f"{jobs} local processes"
            # the first point here: with GSHLAB_JIT=1 it compiles a cold cache once before the workers load it (by
            # default it starts the background compiler, and each process switches where its work pays: gshlab.jit)
            first, rest = batches[0].points[:1], batches[0].points[1:]
            tic = time.perf_counter()
            warm, _ = execute_in_process([make(first)], bar)
            batches[0] = make(rest)
            left = [b for b in batches if b.points]
            rest_seconds = (time.perf_counter() - tic) * sum(len(b.points) for b in left)  # at the first one's pace
            if cores and rest_seconds < WORKERS_START_SECONDS:  # --jobs not given: the workers would not pay
                where = f"this process: shorter than starting {jobs} worker processes"
                packs, envs = execute_in_process(left, bar)
            else:
                packs, envs = execute_local(left, jobs, bar)
            packs = warm + packs
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    packs.sort(key=lambda p: p.first)
    return assemble(lab, base, axes, points, packs, envs, dict(
        command=command, jobs=jobs, scheduler=scheduler, where=where, batch=size,
        batches=len(batches), seconds=seconds, samples=samples, seed=seed, models=models, audit=audit,
        numbers=numbers))


def _frame_of_packs(frames: list):
    """Tables (DataFrames, or :attr:`Packed.frame`'s columns) one after the other as one DataFrame: columns with the
    same names joined array by array, anything else by pandas' concat (the same table either way)."""
    import numpy as np
    import pandas as pd

    if all(isinstance(f, dict) and list(f) == list(frames[0]) for f in frames):
        return pd.DataFrame({c: np.concatenate([f[c] for f in frames]) for c in frames[0]}, copy=False)
    return pd.concat([f if isinstance(f, pd.DataFrame) else pd.DataFrame(f, copy=False) for f in frames],
                     ignore_index=True, sort=False)


def assemble(kind, base, axes, points, packs, envs, info) -> SweepResult:
    """Packed outcomes (sorted by point) -> the long table, the summary, the errors and the metadata."""
    import numpy as np
    import pandas as pd

    keys = [a.key for a in axes]
    key_values = [pd.Series([p[j] for p in points]).to_numpy() for j in range(len(keys))]

    def with_keys(df):
        """Prefix a table that has a ``point`` column with the key columns of its rows' points."""
        idx = df["point"].to_numpy(dtype=np.int64)
        front = pd.DataFrame({k: key_values[j][idx] for j, k in enumerate(keys)}, index=df.index)
        front["point"] = idx
        return pd.concat([front, df.drop(columns="point")], axis=1)

    def joined(tables, empty_columns):
        tables = [t for t in tables if t is not None and len(t)]
        if not tables:
            return pd.DataFrame(columns=keys + ["point"] + empty_columns)
        return with_keys(_frame_of_packs(tables))

    long = joined([p.frame for p in packs], ["model", "status"])
    long = long[[c for c in long.columns if c != "status"] + ["status"]]  # status last
    summary = joined([pd.DataFrame(p.summary) for p in packs if p.summary], ["model", "status"])
    err_cols = ["point", "model", "status", "reason", "message"]
    errors = joined([pd.DataFrame(p.errors, columns=err_cols) for p in packs if p.errors], err_cols[1:])
    cycles = joined([p.cycles for p in packs], []) if any(p.cycles is not None for p in packs) else None
    counts = {s: 0 for s in (STATUS_OK, STATUS_LIMIT, STATUS_FAILED, STATUS_ERROR)}
    for p in packs:
        for row in p.summary:
            counts[row["status"]] += 1
        counts[STATUS_ERROR] += sum(1 for r in p.errors if r["status"] == STATUS_ERROR)
    runs = sum(counts.values())
    meta = {
        "gshlab_version": __version__,
        "command": info["command"],
        "test": kind.name,
        "models": info["models"],
        "keys": [_axis_meta(a) for a in axes],
        "samples": info["samples"],
        "seed": info["seed"] if info["samples"] else None,
        "points": len(points),
        "runs": runs,
        "status": counts,
        "where": info["where"],
        "jobs": info["jobs"],
        "scheduler": info["scheduler"],
        "batch_size": info["batch"],
        "batches": info["batches"],
        "seconds": info["seconds"],
        "task_seconds": sum(p.seconds for p in packs),
        "runs_per_second": runs / info["seconds"] if info["seconds"] > 0 else None,
        "audit": info["audit"],
        "numbers": info["numbers"],
        "base_options": _jsonable_args(base),
        "environment": worker_environment(),
        "workers": envs,
        "units": _units(kind, keys, long, summary, errors, cycles),
    }
    return SweepResult(long, summary, errors, cycles, meta, axes)


def _units(test, keys: list, *tables) -> dict:
    """The unit of every column of the sweep's tables, its keys included (their declarations')."""
    from ..tests_lab.units import key_unit, units_of

    return units_of(*(t.columns for t in tables if t is not None), extra={k: key_unit(test, k) for k in keys})


def _axis_meta(a: Axis) -> dict:
    d = {"key": a.key, "kind": a.kind}
    if a.is_random:
        d.update(random={"low": a.low, "high": a.high, "log": a.log, "integer": a.integer})
    else:
        d["values"] = list(a.values)
    return d


def _jsonable_args(args: dict) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in args.items()}


# ---------------------------------------------------------------------------------------------- Python API
def sweep(test: str, grid: dict | list | None = None, random: dict | list | None = None, samples: int | None = None,
          seed: int = 0, jobs: int | None = 1, scheduler: str | None = None, batch: int | None = None,
          progress: bool = False, audit: bool = True, numbers: bool = True, **options) -> SweepResult:
    """Run ``test`` ('triaxial', 'oedometer', 'cyclic', 'dss', 'envelope') over a grid; returns a
    :class:`SweepResult`.

    ``grid``: ``{"p0": [50, 100], "hs": [1000, 5800]}`` or ``["p0=50,100", ...]``; ``random``: ``{"n": (0.2, 0.4)}``
    (``(low, high, "log")`` for log-uniform) or ``["n=0.2:0.4"]`` with ``samples``/``seed``. ``options`` are the test's
    options as in ``gshlab.triaxial(...)`` (``model=``, ``material=``, ``drained=``, ``params={...}``, ...).
    ``jobs=1`` (the default here) runs in this process, ``jobs=N`` in N local processes, ``jobs=None`` on the
    cores where the sweep is longer than starting them (:data:`WORKERS_START_SECONDS`), ``scheduler=`` on Dask.
    ``audit=False`` skips the lab's post-run estimate of left-out effects (its warnings); the curves are the same.
    ``numbers=False`` leaves the headline numbers out of the summary (about 1.5 times as fast; the tables are the
    same).
    """
    _test(test)
    grid_items = _items(grid, "grid")
    random_items = _items(random, "random")
    swept = {(i[0] if isinstance(i, tuple) else i.split("=", 1)[0]).strip().replace("-", "_")
             for i in grid_items + random_items}
    clash = sorted(swept & set(options))
    if clash:
        raise InputError(f"{clash[0]} is swept; do not also give it as a fixed option")
    return run_sweep(test, options, grid_items, random_items, samples, seed, jobs, scheduler, batch, progress,
                     command=f"gshlab.sweep({test!r})", audit=audit, source="api", numbers=numbers)


def _items(spec, what: str) -> list:
    """``grid``/``random`` of :func:`sweep` -> items for :func:`~gshlab.studies.grid.build_axes`: a dict gives
    ``(key, values)`` pairs (the values stay Python values, checked as keywords are), a string or a list of strings
    the command line's ``KEY=...`` items."""
    if spec is None:
        return []
    if isinstance(spec, str):
        return [spec]
    if isinstance(spec, dict):
        out = []
        for k, v in spec.items():
            if not isinstance(k, str):
                raise InputError(f"{what}: keys are option or parameter names, got {k!r}")
            if what == "grid" and (isinstance(v, (str, bool, int, float)) or not hasattr(v, "__iter__")):
                v = [v]
            out.append((k, tuple(v) if what == "grid" else v))
        return out
    if isinstance(spec, (list, tuple)) and all(isinstance(s, str) for s in spec):
        return list(spec)
    raise InputError(f"{what} must be a dict {{key: values}} or a list of 'KEY=...' texts, got {spec!r}")
