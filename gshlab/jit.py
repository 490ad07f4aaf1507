"""The kernels, compiled or interpreted: which one a process runs, and the disk cache of the compiled ones.

Every kernel in gshlab (model rates, mixed-control solve, Runge-Kutta loop, the audit) is written once, in the
subset of Python + NumPy that numba compiles, and marked with :func:`kernel`. Both forms compute the same numbers
bit for bit (tests/test_jit_paths.py holds them equal), so which one runs changes the time a command takes, never a
result; every run reports the one it used (``backend`` in the JSON, ``--verbose``). ``GSHLAB_JIT`` chooses:

* unset or ``auto`` (the default): a process starts on the interpreted kernels — numba is not even imported — and
  switches to the compiled ones (loaded from the disk cache) once its interpreted work has cost about what loading
  them costs (:data:`SWITCH_SECONDS`, the rule of the ski rental: at most about twice what the better choice costs). A
  segment of a path that outgrows its interpreted step budget is redone compiled from its start, which gives the
  same numbers. A short command (the README's) therefore never loads numba, a long one runs compiled after a
  fraction of a second; a sweep's batch, whose work is known from its first point, switches right after that point
  where the batch would pass SWITCH_SECONDS anyway (:func:`expect`). A cache that is not complete yet is filled by
  one detached, niced background process (``python -m gshlab.warm``, :func:`start_background`): no command waits
  for a compile; until it is done, commands run interpreted. ``GSHLAB_BACKGROUND_COMPILE=0`` keeps that process
  from starting (the cache is then filled only by ``python -m gshlab.warm`` or ``GSHLAB_JIT=1`` runs).
* ``1``: compiled always; a cold cache is compiled in the foreground, the first time a kernel is needed (one stderr
  line says so, a terminal also gets a running count).
* ``0``: interpreted always (numba is never imported, nothing is compiled).

(``true``/``yes``/``on`` mean 1, ``false``/``no``/``off`` mean 0, any other value means ``auto``.)

The compiled code is cached on disk, in a folder keyed by a **content hash** of every kernel source file and the
numba, llvmlite, numpy and Python versions (:func:`cache_key`): numba invalidates a cached function only when *its
own* source file changes, not when a kernel it calls (in another file) does, so any edit of a kernel file starts a
fresh cache, while a reinstall of the same code (new file times, another folder) finds the old one. Inside that folder
the files are placed by their path within the package, not by where the package is installed.

The cache cannot lie: every entry carries the SHA-256 of its contents and the identity of what was compiled into it
(the kernel's file, name, line and source hash, the signature), written when it is compiled and checked when it is
loaded. An entry that fails the check — changed bytes, a file swapped for another kernel's, truncated, garbage — is
removed with one warning line and compiled again; a cache that cannot be written is skipped. Entries are written
under a lock and published by an atomic rename, so concurrent processes (commands, the background compiler) never
see half an entry or take another's name.
"""
from __future__ import annotations

import contextlib
import contextvars
import functools
import hashlib
import os
import sys
import threading
import time
import types
import weakref
from pathlib import Path


def _mode(value: str | None) -> str:
    v = (value or "auto").strip().lower()
    if v in ("0", "false", "no", "off", "python"):
        return "python"
    if v in ("1", "true", "yes", "on", "numba"):
        return "numba"
    return "auto"


#: "auto", "numba" (GSHLAB_JIT=1) or "python" (GSHLAB_JIT=0, or numba not importable)
MODE = _mode(os.environ.get("GSHLAB_JIT"))
ENABLED = MODE != "python"  # compiled kernels may run in this process (kept for callers of the old name)

_PACKAGE = Path(__file__).resolve().parent

#: the parts of the package that hold kernels or decide their machine code (the CLI, the lab layer, the plots and the
#: choice of backend in this file can change without a recompile)
_KERNEL_SOURCES = ("_codegen.py", "tensor.py", "models", "engine")
#: the layout of a cache entry (:class:`_VerifiedFile`); part of the key, so a new layout starts a fresh folder
ENTRY_FORMAT = b"gshlab-kernel-1\n"
#: a cold compile of the kernels one lab test needs (vw triaxial, 2-core machine): what the notice announces
COMPILE_SECONDS = 75
#: interpreted kernel time after which a process switches to the compiled kernels of a complete cache: about what
#: switching costs — numba's import (0.3 s of CPU on this project's machine) and its first use with the kernels of
#: a GSH and a vw triaxial loaded from the cache (0.6-0.7 s)
SWITCH_SECONDS = 1.0
#: what one interpreted step costs (CPU seconds) before a process has measured its own (explicit, implicit methods)
PRIOR_STEP_SECONDS = (0.003, 0.025)
#: the file the background compiler writes when the cache holds every kernel the lab tests use
DONE_FILE = "warm.done"


# ---------------------------------------------------------------------------------------------- cache folder
def kernel_files(root: Path | None = None) -> list[Path]:
    """The kernel source files under the package folder ``root`` (default: this package), sorted."""
    root = _PACKAGE if root is None else Path(root)
    files: list[Path] = []
    for part in _KERNEL_SOURCES:
        p = root / part
        files.extend(p.rglob("*.py") if p.is_dir() else [p])
    return sorted(files)


def kernel_source_hash(root: Path | None = None) -> str:
    """SHA-1 over the package-relative name and the content of every kernel source file: equal code, equal hash
    (file times and the install folder do not enter)."""
    root = _PACKAGE if root is None else Path(root)
    h = hashlib.sha1()
    for f in kernel_files(root):
        h.update(f.relative_to(root).as_posix().encode() + b"\0")
        h.update(f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=None)
def installed_version(name: str) -> str | None:
    """The installed version of distribution ``name`` without importing it (its ``.dist-info`` folder beside the
    package; importlib.metadata where there is none), None when it is not installed. Read once per process."""
    import importlib.util

    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin:
        return None
    site = os.path.dirname(os.path.dirname(spec.origin))
    with contextlib.suppress(OSError):
        for entry in os.listdir(site):
            if entry.startswith(name + "-") and entry.endswith((".dist-info", ".egg-info")):
                return entry[len(name) + 1:].rsplit(".", 1)[0].split("-")[0]
    try:
        from importlib.metadata import version

        return version(name)
    except Exception:  # noqa: BLE001 - an unusual installation: the key says so
        return "unknown"


def cache_key(root: Path | None = None) -> str:
    """The cache folder's name: the kernel sources' content hash, the entry format and the versions of what compiles
    them (read without importing them)."""
    numba_version = installed_version("numba")
    versions = (f"numba {numba_version} llvmlite {installed_version('llvmlite')} numpy {installed_version('numpy')}"
                if numba_version else "no numba")
    versions += f" python {sys.version.split()[0]} {os.uname().machine if hasattr(os, 'uname') else sys.platform}"
    text = f"{kernel_source_hash(root)} {ENTRY_FORMAT.decode().strip()} {versions}"
    return "numba-" + hashlib.sha1(text.encode()).hexdigest()[:16]


def cache_root() -> str:
    """Where the kernel caches live: ``$GSHLAB_CACHE_DIR``, else ``$XDG_CACHE_HOME/gshlab`` or ``~/.cache/gshlab``."""
    return os.environ.get("GSHLAB_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "gshlab")


_FOLDER: list = []  # this process's cache folder, once known


def cache_folder() -> str:
    """This code's cache folder (made if missing; a temporary folder where the cache root cannot be written)."""
    if not _FOLDER:
        key = cache_key()
        target = os.path.join(cache_root(), key)
        try:
            os.makedirs(target, exist_ok=True)
            if not os.access(target, os.W_OK | os.X_OK):
                raise PermissionError(target)
        except OSError:
            import tempfile

            target = os.path.join(tempfile.gettempdir(), "gshlab-" + key)
            os.makedirs(target, exist_ok=True)
        _FOLDER.append(target)
    return _FOLDER[0]


def _prune(root: str, keep: str, age_s: float = 86400.0) -> None:
    """Remove caches of other source versions not used for a day (several checkouts may share one root)."""
    import shutil

    try:
        now = time.time()
        for d in os.scandir(root):
            if d.is_dir() and d.name.startswith("numba-") and d.name != keep and now - d.stat().st_mtime > age_s:
                shutil.rmtree(d.path, ignore_errors=True)
    except OSError:
        pass


@contextlib.contextmanager
def _exclusive(path: str, wait: bool = True):
    """An exclusive lock on the file ``path`` (POSIX flock; where there is none, no lock) for the block; yields False
    instead of waiting when ``wait`` is false and another process holds it."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield True
        return
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except OSError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


# ---------------------------------------------------------------------------------------------- messages
#: where the cache notices go (None: sys.stderr at the time); a sweep point collects its stderr but not these
_MESSAGES: contextvars.ContextVar = contextvars.ContextVar("gshlab_jit_messages", default=None)
_said: set = set()  # which one-per-process notices were printed


@contextlib.contextmanager
def messages_to(stream):
    """Send the cache's notices to ``stream`` inside this block (even if stderr is redirected there)."""
    token = _MESSAGES.set(stream)
    try:
        yield
    finally:
        _MESSAGES.reset(token)


def _say(key: str, text: str) -> None:
    """One line on stderr, once per process and ``key``."""
    if key in _said:
        return
    _said.add(key)
    stream = _MESSAGES.get() or sys.stderr
    with contextlib.suppress(Exception):  # a closed stderr does not stop a run
        stream.write(text + "\n")
        stream.flush()


class _CompileNotice:
    """Before the first compile of a process: one line; on a terminal a running count beside it, cleared when the
    outermost compile returns (so no later output lands on that line)."""

    def __init__(self):
        self.depth = 0
        self.done = 0

    def start(self) -> None:
        _say("compile", f"gshlab: compiling kernels (once, about {COMPILE_SECONDS} s)…")
        self.depth += 1

    def end(self) -> None:
        self.depth = max(self.depth - 1, 0)
        self.done += 1
        stream = _MESSAGES.get() or sys.stderr
        with contextlib.suppress(Exception):
            if not stream.isatty():
                return
            stream.write(f"\r  {self.done} kernels compiled" if self.depth else "\r\033[K")
            stream.flush()


_NOTICE = _CompileNotice()
_KERNELS = weakref.WeakSet()  # the dispatchers made by kernel(): only their compiles are announced
_LOADED = weakref.WeakSet()  # the kernels is_compiled found with machine code


def _ours(event) -> bool:
    return (event.data or {}).get("dispatcher") in _KERNELS


# ---------------------------------------------------------------------------------------------- the kernels
_ACTIVE = False  # the compiled kernels are in place in this process
_CODEGEN = None  # gshlab._codegen, once active
_CACHE_CLASS = None  # the _Cache class below, once active
#: (stand-in, build) of each kernel made before the switch: the interpreted stand-in every module holds, and what
#: makes its compiled form
_PENDING: list = []
_SWITCHING = threading.Lock()  # one thread switches


def _stand_in(fn):
    """A copy of ``fn`` (same code, globals, defaults, closure): an object of its own, so that a module that binds
    one function under two names, once as a kernel and once as plain Python, gets only the first switched."""
    twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__)
    twin.__kwdefaults__ = fn.__kwdefaults__
    twin.__qualname__, twin.__doc__, twin.__module__ = fn.__qualname__, fn.__doc__, fn.__module__
    twin.__dict__.update(fn.__dict__)
    return twin


def kernel(fn=None, *, inline: bool = False, counted: bool = True, interpreted=None):
    """Mark ``fn`` as a kernel: compiled with numba (cached on disk) where this process runs compiled kernels, plain
    Python where it runs interpreted ones (until :func:`activate`). ``inline``: numba copies the function into each
    kernel that calls it (``@kernel(inline=True)``). ``interpreted``: the Python form, where ``fn`` alone would not
    give numba's numbers on numpy's scalars (an interpreted kernel's array elements): the one case is a complex
    quotient, :func:`gshlab.engine.linalg.quotient`.

    ``counted=False``: no reference counting of the arrays it handles (numba's ``_nrt=False``; the kernels it calls
    are compiled the same way, so mark them too), for a kernel that allocates no array (its scratch comes from
    :func:`scratch6` / :func:`scratch66` or its caller), returns none and keeps none beyond the call. A right-hand
    side handles some twenty arrays (the control, the workspace, views of the state) on four levels of calls, and
    each counted one costs two atomic operations per level: about 200 per evaluation (counted with gdb), most of its
    time: uncounted, a GSH right-hand side takes 0.67 µs instead of 1.81, a vw one 0.65 instead of 1.56."""
    if fn is None:
        return lambda f: kernel(f, inline=inline, counted=counted, interpreted=interpreted)
    if _ACTIVE:
        return _compiled(fn, inline, counted)
    if MODE == "python":
        return fn if interpreted is None else interpreted
    twin = _stand_in(fn if interpreted is None else interpreted)
    _PENDING.append((twin, lambda: _compiled(fn, inline, counted)))
    return twin


def _compiled(fn, inline: bool, counted: bool):
    disp = _CODEGEN.dispatcher(fn, inline, counted)
    disp._cache = _CACHE_CLASS(fn)  # what cache=True does, with the verified cache below
    _KERNELS.add(disp)
    return disp


def _stack_array(shape: tuple):
    """``scratch6`` / ``scratch66``: a kernel's scratch array (gshlab._codegen.stack_array); ``np.empty(shape)``
    when called from Python."""

    import numpy as np

    def scratch():
        return np.empty(shape)

    if _ACTIVE:
        return _CODEGEN.stack_array(shape, scratch)
    if MODE != "python":
        _PENDING.append((scratch, lambda: _CODEGEN.stack_array(shape, scratch)))
    return scratch


def activate() -> bool:
    """Switch this process to the compiled kernels: import numba, open the cache, make every kernel's dispatcher and
    put it wherever gshlab's modules hold the interpreted one (module globals, class attributes that are tuples of
    kernels). Code already running keeps what it holds; the next call finds the compiled kernel. False (and nothing
    changes) where numba cannot be imported or GSHLAB_JIT=0."""
    if _ACTIVE:
        return True
    if MODE == "python":
        return False
    with _SWITCHING:
        return _activate()


def _activate() -> bool:
    global _ACTIVE, _CODEGEN, _CACHE_CLASS, MODE, ENABLED
    if _ACTIVE:
        return True
    try:
        _CACHE_CLASS = _setup_numba()
        from . import _codegen
    except Exception:  # numba missing or broken: interpreted, as GSHLAB_JIT=0
        MODE, ENABLED = "python", False
        _PENDING.clear()
        return False
    _CODEGEN = _codegen
    _ACTIVE = True
    pending, _PENDING[:] = list(_PENDING), []
    swap = {id(stand_in): build() for stand_in, build in pending}  # the scratch first: they decide UNCOUNTED
    _switch_references(swap)
    return True


def _switch_references(swap: dict) -> None:
    """Replace every stand-in held by a module of this package (a global, or an element of a class's tuple
    attribute such as a model's ``kernels``) by its compiled kernel."""
    def switched(value):
        return swap.get(id(value), value)

    for name, module in list(sys.modules.items()):
        if module is None or not (name == __package__ or name.startswith(__package__ + ".")):
            continue
        space = vars(module)
        for key, value in list(space.items()):
            if id(value) in swap:
                space[key] = swap[id(value)]
            elif isinstance(value, type) and value.__module__ == name:
                for attr, held in list(vars(value).items()):
                    if isinstance(held, tuple) and any(id(x) in swap for x in held):
                        items = [switched(x) for x in held]
                        setattr(value, attr, type(held)(*items) if hasattr(held, "_fields") else tuple(items))


def active() -> bool:
    """Whether this process runs the compiled kernels now."""
    return _ACTIVE


def backend() -> str:
    """'numba' or 'python': which kernels run in this process now."""
    return "numba" if _ACTIVE else "python"


def mode() -> str:
    """'auto', 'numba' or 'python': how this process chooses (GSHLAB_JIT; 'python' where numba is missing)."""
    return MODE


def is_compiled(fn) -> bool:
    """Whether ``fn`` (a kernel) has machine code in this process (always true for an interpreted kernel: there is
    nothing to compile). Remembered once true (a dispatcher keeps its machine code; asking numba costs tens of µs,
    every run asks)."""
    if not _ACTIVE or fn in _LOADED or getattr(fn, "signatures", None) is None:
        return True
    if fn.signatures:
        _LOADED.add(fn)
        return True
    return False


def compile_for(fn, args) -> None:
    """Compile ``fn`` for the types of ``args`` (or load it from the disk cache) without running it."""
    if _ACTIVE and hasattr(fn, "compile"):
        import numba

        fn.compile(tuple(numba.typeof(a) for a in args))


# ---------------------------------------------------------------------------------------------- the choice
_SPENT = [0.0, 0]  # interpreted kernel seconds and steps of this process
_READY = {"done": False, "checked": -1e9}


def note_interpreted(seconds: float, steps: int = 0) -> None:
    """Book interpreted kernel work (a segment, an audit: CPU seconds, as the switch's cost is measured, so that a
    loaded machine does not change the choice) toward the switch."""
    if not _ACTIVE:
        _SPENT[0] += seconds
        _SPENT[1] += steps


def cache_complete() -> bool:
    """Whether the cache holds the compiled kernels of every lab test (the background compiler's mark; looked for
    at most every half second)."""
    if _READY["done"]:
        return True
    now = time.monotonic()
    if now - _READY["checked"] >= 0.5:
        _READY["checked"] = now
        _READY["done"] = os.path.exists(os.path.join(cache_folder(), DONE_FILE))
        _reap()
    return _READY["done"]


def consider_switch() -> bool:
    """At a point where the kernels may change (between segments, before an audit): switch to the compiled ones if
    this process runs ``auto``, has spent :data:`SWITCH_SECONDS` interpreted and the cache is complete; start the
    background compiler where it is not. Whether compiled kernels run now."""
    return expect(0.0)


def expect(seconds: float) -> bool:
    """Before work known to cost about ``seconds`` more interpreted (the rest of a sweep's batch, from its first
    point): :func:`consider_switch`, counting that work as spent — a process that will pass SWITCH_SECONDS anyway
    switches now instead of after renting that long. Whether compiled kernels run now."""
    global MODE, ENABLED
    if _ACTIVE or MODE != "auto":
        return _ACTIVE
    if installed_version("numba") is None:  # nothing to switch to, nothing to compile: as GSHLAB_JIT=0
        MODE, ENABLED = "python", False
        return False
    if not cache_complete():
        start_background()
        return False
    return _SPENT[0] + seconds >= SWITCH_SECONDS and activate()


def interpreted_seconds() -> float:
    """The interpreted kernel work (CPU seconds) this process has booked (:func:`note_interpreted`)."""
    return _SPENT[0]


def step_budget(max_steps: int, implicit: bool = False) -> int | None:
    """Before a piece of work that can be redone from its start (a segment): None — run it as it is, on the kernels
    in place; or the steps it may take interpreted (fewer than ``max_steps``: if it needs more, the caller calls
    :func:`activate` and redoes it compiled). The budget is what is left of :data:`SWITCH_SECONDS`, in steps at
    this process's measured cost per interpreted step (a prior before it has one)."""
    if consider_switch() or MODE != "auto" or not cache_complete():
        return None
    seconds, steps = _SPENT
    per_step = seconds / steps if steps >= 50 else PRIOR_STEP_SECONDS[bool(implicit)]
    budget = int(max(SWITCH_SECONDS - seconds, 0.0) / per_step) + 1
    return budget if budget < max_steps else None


# ---------------------------------------------------------------------------------------------- background compiler
_BACKGROUND: dict = {"tried": False, "pid": None}


def start_background() -> bool:
    """Start the background compiler (``python -m gshlab.warm --background``: niced, in a session of its own, its
    output in the cache folder's ``warm.log``) unless the cache is complete, one is running already (it holds
    ``warm.lock``), one failed in the last hour (``warm.failed``), this process tried before, or
    GSHLAB_BACKGROUND_COMPILE=0. True if it started one."""
    if _BACKGROUND["tried"] or MODE != "auto" or os.environ.get("GSHLAB_BACKGROUND_COMPILE", "1").strip() == "0":
        return False
    _BACKGROUND["tried"] = True
    try:
        folder = cache_folder()
        if os.path.exists(os.path.join(folder, DONE_FILE)):
            return False
        failed = os.path.join(folder, "warm.failed")
        if os.path.exists(failed) and time.time() - os.stat(failed).st_mtime < 3600:
            return False
        with _exclusive(os.path.join(folder, "warm.lock"), wait=False) as free:
            if not free:
                return False
        env = dict(os.environ, GSHLAB_JIT="1")
        env["PYTHONPATH"] = os.pathsep.join(x for x in (str(_PACKAGE.parent), os.environ.get("PYTHONPATH")) if x)
        argv = [sys.executable, "-m", "gshlab.warm", "--background"]
        log = os.path.join(folder, "warm.log")
        if hasattr(os, "posix_spawn"):
            actions = [(os.POSIX_SPAWN_OPEN, 0, os.devnull, os.O_RDONLY, 0),
                       (os.POSIX_SPAWN_OPEN, 1, log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644),
                       (os.POSIX_SPAWN_DUP2, 1, 2)]
            _BACKGROUND["pid"] = os.posix_spawn(sys.executable, argv, env, file_actions=actions, setsid=True)
        else:  # pragma: no cover - not POSIX
            import subprocess

            with open(log, "ab") as out:
                subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                                 creationflags=getattr(subprocess, "DETACHED_PROCESS", 0))
        return True
    except OSError:  # no cache folder, no process: the run goes on interpreted
        return False


def _reap() -> None:
    """Collect the background compiler this process started once it has ended (no zombie in a long session)."""
    pid = _BACKGROUND["pid"]
    if pid is not None:
        with contextlib.suppress(OSError):
            if os.waitpid(pid, os.WNOHANG)[0] == pid:
                _BACKGROUND["pid"] = None


# ---------------------------------------------------------------------------------------------- numba and its cache
class CacheEntryMismatch(Exception):
    """A cache entry is not what was compiled for the kernel that asks for it."""


def _setup_numba():
    """Import numba, point its cache at :func:`cache_folder`, announce compiles: the cache class of the kernels."""
    import pickle

    import numba
    from numba.core import caching, event

    folder = cache_folder()
    numba.config.CACHE_DIR = folder
    with contextlib.suppress(OSError):
        os.utime(folder)  # in use: _prune of another checkout keeps it
    _prune(os.path.dirname(folder), keep=os.path.basename(folder))

    class PackageLocator(caching._CacheLocator):
        """Cache files of gshlab's kernels by their path inside the package (not the install folder), stamped
        with the content hash of their source file."""

        def __init__(self, py_func, py_file):
            self._rel = Path(py_file).resolve().relative_to(_PACKAGE)
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(numba.config.CACHE_DIR, *self._rel.parent.parts)

        def get_cache_path(self):
            return self._cache_path

        def get_source_stamp(self):
            return hashlib.sha256((_PACKAGE / self._rel).read_bytes()).hexdigest()

        def get_disambiguator(self):
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            try:
                self = cls(py_func, py_file)
                self.ensure_cache_path()
            except (ValueError, OSError):  # not a file of this package, or no writable cache
                return None
            return self

    class Impl(caching.FunctionCache._impl_class):
        _locator_classes = [PackageLocator, *caching.FunctionCache._impl_class._locator_classes]

    class VerifiedFile(caching.IndexDataCacheFile):
        """numba's index and data files, each data file carrying the SHA-256 of its contents and the identity of
        what it holds (``identity``: the kernel's file, name, line and source stamp; the signature's digest),
        checked on load. Written data first, then the index, under a lock of the folder, each by atomic rename."""

        def __init__(self, cache_path, filename_base, source_stamp, identity):
            super().__init__(cache_path, filename_base, source_stamp)
            self._identity = identity

        def _meta(self, key) -> bytes:
            return f"{self._identity}\n{hashlib.sha256(repr(key).encode()).hexdigest()}".encode()

        def save(self, key, data):
            with _exclusive(os.path.join(self._cache_path, ".lock")):
                overloads = self._load_index()
                name = overloads.get(key)
                if name is None:
                    taken = set(overloads.values())
                    name = next(n for n in map(self._data_name, range(1, len(taken) + 2)) if n not in taken)
                    overloads[key] = name
                meta, payload = self._meta(key), self._dump(data)
                body = len(meta).to_bytes(4, "little") + meta + payload
                with self._open_for_write(self._data_path(name)) as f:
                    f.write(ENTRY_FORMAT + hashlib.sha256(body).digest() + body)
                caching._cache_log("[cache] data saved to %r", self._data_path(name))
                self._save_index(overloads)

        def load(self, key):
            overloads = self._load_index()
            name = overloads.get(key)
            if name is None:
                return None
            path = self._data_path(name)
            try:
                with open(path, "rb") as f:
                    raw = f.read()
            except OSError:  # removed while the index still names it
                return None
            caching._cache_log("[cache] data loaded from %r", path)
            head = len(ENTRY_FORMAT)
            body = raw[head + 32:]
            if raw[:head] != ENTRY_FORMAT or hashlib.sha256(body).digest() != raw[head:head + 32]:
                raise CacheEntryMismatch(f"{name}: its contents are not what was written (checksum)")
            n = int.from_bytes(body[:4], "little")
            if body[4:4 + n] != self._meta(key):
                raise CacheEntryMismatch(f"{name}: it holds another kernel or signature than its index says")
            return pickle.loads(body[4 + n:])

    class Cache(caching.FunctionCache):
        """numba's per-function cache, verified, that never fails a run: an entry that fails its check or does not
        load is removed and compiled again (one warning line), an unwritable cache is skipped."""

        _impl_class = Impl

        def __init__(self, py_func):
            super().__init__(py_func)
            locator = self._impl.locator
            where = getattr(locator, "_rel", None) or self._cache_path
            stamp = locator.get_source_stamp()
            self._cache_file = VerifiedFile(self._cache_path, self._impl.filename_base, stamp,
                                            f"{Path(where).as_posix()} {self._impl.filename_base} {stamp!r}")

        def load_overload(self, sig, target_context):
            try:
                return super().load_overload(sig, target_context)
            except Exception as e:  # noqa: BLE001 - whatever is in the file, compiling again is the answer
                self._remove_entry()
                _say("damaged", f"gshlab: warning: a compiled-kernel cache entry in {self.cache_path} could not "
                                f"be loaded ({type(e).__name__}: {' '.join(str(e).split())[:120]}); removed, "
                                "compiling again")
                _said.add("compile")  # the warning says it: no second line for this compile
                return None

        def save_overload(self, sig, data):
            try:
                super().save_overload(sig, data)
            except Exception as e:  # noqa: BLE001
                _say("unsaved", f"gshlab: warning: cannot save compiled kernels in {self.cache_path} "
                                f"({type(e).__name__}: {e}); they will be compiled again next time")

        def _remove_entry(self) -> None:
            import glob

            base = os.path.join(self.cache_path, self._impl.filename_base)
            with _exclusive(os.path.join(self.cache_path, ".lock")):
                for f in [base + ".nbi", *glob.glob(glob.escape(base) + ".*.nbc")]:
                    with contextlib.suppress(OSError):
                        os.remove(f)

    class Listener(event.Listener):
        def on_start(self, ev):
            if _ours(ev):
                _NOTICE.start()

        def on_end(self, ev):
            if _ours(ev):
                _NOTICE.end()

    event.register("numba:compile", Listener())
    return Cache


# ---------------------------------------------------------------------------------------------- stack scratch
scratch6 = _stack_array((6,))  #: ``scratch6()``: a 6-vector of scratch in a kernel (uninitialised)
scratch66 = _stack_array((6, 6))  #: ``scratch66()``: a 6x6 matrix of scratch in a kernel (uninitialised)

if MODE == "numba":
    activate()  # GSHLAB_JIT=1: compiled from the first kernel on
