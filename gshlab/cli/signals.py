"""Stop signals of the ``gshlab`` process: Ctrl-C (SIGINT), SIGTERM and SIGHUP end it with 130, 143 and 129 (128 + the
signal number) in every phase, with every output either complete and in place or untouched.

One handler serves the three signals, and what it does depends on the phase of the process:

* ``start`` — importing the command line (from the first line of :mod:`gshlab.cli` on; the interpreter's own start
  before it is not ours): nothing is written yet, so the process ends at once with its code and one ``Error:`` line.
* ``run`` — the command: the first signal raises (KeyboardInterrupt for SIGINT, :class:`Stopped` otherwise), so that
  every ``finally`` runs on the way out — temporary files removed, sweep workers shut down — and the entry point
  turns it into the exit code. Never inside compiled code: a kernel returns to Python at bounded intervals
  (gshlab.engine.segment) and the signal is raised there; nor while numba boxes a value by calling Python (its
  unpickling of a class, whose failure numba does not check), nor while the command's outputs are renamed into
  place (they are replaced together, gshlab.io): then the signal is made pending again a millisecond later, and
  the command's end handles it if that has not happened yet.
* ``stopping`` — after the first signal: the cleanup runs to its end, later signals are ignored.
* ``done`` — the command finished and flushed its outputs (interpreter shutdown): the process ends at once with the
  signal's code; there is nothing left to clean up.

A signal ignored when the process started (``nohup``, a background job's SIGINT) stays ignored. The program holds
numpy's BLAS to one thread (:func:`one_thread`): a signal the kernel delivers to a library's thread reaches the main
thread's handler only at its next bytecode, which at interpreter shutdown may never come. Only the standard
library is imported here: the handlers are installed before anything else of the command line loads.
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys

#: the signals that stop a command (the exit code is 128 + the number: 130, 143, 129)
NAMES = ("SIGINT", "SIGTERM", "SIGHUP")
EXIT_INTERRUPTED = 128 + signal.SIGINT

_phase = "start"
#: a signal put off (numba boxing, the renames) and not yet handled: the command's end handles it if its timer has not
_pending: int | None = None


class Stopped(BaseException):
    """A stop signal (SIGTERM, SIGHUP) as an exception, so that every ``finally`` runs on the way out: temporary files
    are removed, worker processes shut down. A BaseException: no ``except Exception`` takes it for a failure."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def message(signum: int) -> str:
    """The ``Error:`` line of a command ended by ``signum``."""
    return "Error: interrupted" if signum == signal.SIGINT else f"Error: stopped by signal {signum}"


def _in_numba_boxing(frame) -> bool:
    """Whether Python code runs for numba's boxing of a compiled function's value (``_numba_unpickle``): an exception
    raised there comes back to compiled code that does not check for it."""
    while frame is not None:
        if frame.f_code.co_name == "_numba_unpickle":
            return True
        frame = frame.f_back
    return False


def _committing() -> bool:
    """Whether the command's outputs are being renamed into place (gshlab.io): they are replaced together."""
    io = sys.modules.get("gshlab.io")
    return bool(io is not None and io.committing())


def _again_soon(signum: int, after: float = 1e-3) -> None:
    """The signal pending again in ``after`` seconds (from another thread: raised here, it would be handled at the
    handler's next bytecode, inside the handler), when numba's helper has long returned and the renames are done
    (if not, it is put off again)."""
    import _thread
    import threading

    timer = threading.Timer(after, _thread.interrupt_main, args=(signum,))
    timer.daemon = True
    timer.start()


def _exit_now(signum: int, say: bool) -> None:
    if say:
        with contextlib.suppress(OSError):
            os.write(2, (message(signum) + "\n").encode())
    os._exit(128 + signum)


def _stop(signum: int):
    global _phase, _pending
    _phase, _pending = "stopping", None
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Stopped(signum)


def _handler(signum, frame):
    global _pending
    if _phase == "stopping":
        return
    if _phase != "run":
        _exit_now(signum, say=_phase == "start")
    if _in_numba_boxing(frame) or _committing():
        _pending = signum
        _again_soon(signum)
        return
    _stop(signum)


#: the thread pools of numpy's BLAS libraries, held to one thread in the gshlab program (:func:`one_thread`)
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def one_thread() -> None:
    """Keep the ``gshlab`` process to its main thread: numpy's OpenBLAS starts a worker thread when it loads, and the
    kernel may deliver a stop signal to that thread; its C handler then flags it for the main thread, which at
    interpreter shutdown may have run its last bytecode — the signal lost, exit 0 (seen in 6 of 30 SIGHUPs at
    shutdown on a loaded two-core machine, none with one thread). gshlab's matrices are 6 × 6: BLAS threads buy
    nothing there. Set before numpy is imported; a value the user set is kept."""
    for name in BLAS_THREADS:
        os.environ.setdefault(name, "1")


def install() -> dict:
    """Install the handler for the stop signals not ignored (main thread only); returns the old handlers."""
    import threading

    old = {}
    if threading.current_thread() is not threading.main_thread():
        return old
    for name in NAMES:
        sig = getattr(signal, name, None)
        if sig is None or signal.getsignal(sig) is signal.SIG_IGN:
            continue
        old[sig] = signal.signal(sig, _handler)
    return old


@contextlib.contextmanager
def command():
    """The ``run`` phase around one command (handlers installed for it, the old ones back afterwards when the
    command line runs inside another program); ``done`` after it."""
    global _phase
    old = install()
    _phase = "run"
    try:
        yield
    finally:
        try:
            if _pending is not None and _phase == "run":  # put off during the last renames, its timer not run yet
                _stop(_pending)  # (a daemon thread dies with the process): the command ends as the signal says
        finally:
            if _phase == "run":  # after a stop signal the process stays "stopping" to its end
                _phase = "done"
            for sig, handler in old.items():
                if handler is not _handler:
                    signal.signal(sig, handler)


def is_the_program() -> bool:
    """Whether this process is the ``gshlab`` command (its console script, or ``python -m gshlab``), not a program
    that imports the command line (tests, notebooks)."""
    main = sys.modules.get("__main__")
    spec = getattr(main, "__spec__", None)
    if spec is not None and spec.name == "gshlab.__main__":
        return True
    return os.path.basename(getattr(main, "__file__", None) or "").split(".")[0] in ("gshlab", "gshlab-script")
