"""Optional compilation of the hot path.

Every kernel in gshlab (model rates, mixed-control solve, Runge-Kutta loop) is written once, in the subset of
Python + NumPy that numba compiles. ``kernel`` compiles it with numba when numba is importable and the environment
variable ``GSHLAB_JIT`` is not ``0``; otherwise the very same function runs as plain Python. The test suite runs
both paths and checks that they agree.

Compiled code is cached on disk, in a folder keyed by a **content hash** of every kernel source file and the
numba, numpy and Python versions (:func:`cache_key`): numba invalidates a cached function only when *its own* source
file changes, not when a kernel it calls (in another file) does, so any edit of a kernel file starts a fresh cache,
while a reinstall of the same code (new file times, another folder) finds the old one. Inside that folder the files
are placed by their path within the package, not by where the package is installed.

The cache never stops a run: an entry that fails to load (truncated, garbage, written by something else) is removed
with one warning line and compiled again; a cache that cannot be written is skipped. Before the first compile of a
process one stderr line says so (a terminal also gets a running count); a warm cache prints nothing. numba is
imported on first use of a kernel module, never by ``gshlab --help``.
"""
from __future__ import annotations

import contextlib
import contextvars
import glob
import hashlib
import os
import platform
import shutil
import sys
import tempfile
import time
import weakref
from pathlib import Path

ENABLED = os.environ.get("GSHLAB_JIT", "1").strip().lower() not in ("0", "false", "no", "off")

_PACKAGE = Path(__file__).resolve().parent

#: the parts of the package that hold kernels (the CLI, the lab layer and the plots can change without a recompile)
_KERNEL_SOURCES = ("jit.py", "tensor.py", "models", "engine")
#: a cold compile of the kernels one lab test needs (vw triaxial, 2-core machine): what the notice announces
COMPILE_SECONDS = 75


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


def cache_key(root: Path | None = None) -> str:
    """The cache folder's name: the kernel sources' content hash and the versions of what compiles them."""
    try:
        import numba
        import numpy

        versions = f"numba {numba.__version__} numpy {numpy.__version__}"
    except ImportError:
        versions = "no numba"
    versions += f" python {platform.python_version()} {platform.machine()}"
    h = hashlib.sha1(f"{kernel_source_hash(root)} {versions}".encode()).hexdigest()[:16]
    return "numba-" + h


def _cache_dir() -> str:
    root = os.environ.get("GSHLAB_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "gshlab")
    key = cache_key()
    target = os.path.join(root, key)
    try:
        os.makedirs(target, exist_ok=True)
        tempfile.TemporaryFile(dir=target).close()
        os.utime(target)  # in use: _prune of another checkout keeps it
    except OSError:
        target = os.path.join(tempfile.gettempdir(), "gshlab-" + key)
        os.makedirs(target, exist_ok=True)
    _prune(os.path.dirname(target), keep=os.path.basename(target))
    return target


def _prune(root: str, keep: str, age_s: float = 86400.0) -> None:
    """Remove caches of other source versions not used for a day (several checkouts may share one root)."""
    try:
        now = time.time()
        for d in os.scandir(root):
            if d.is_dir() and d.name.startswith("numba-") and d.name != keep and now - d.stat().st_mtime > age_s:
                shutil.rmtree(d.path, ignore_errors=True)
    except OSError:
        pass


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


def _listen_for_compiles(event_module) -> None:
    class Listener(event_module.Listener):
        def on_start(self, event):
            if _ours(event):
                _NOTICE.start()

        def on_end(self, event):
            if _ours(event):
                _NOTICE.end()

    event_module.register("numba:compile", Listener())


_KERNELS = weakref.WeakSet()  # the dispatchers made by kernel(): only their compiles are announced
_LOADED = weakref.WeakSet()  # the kernels is_compiled found with machine code


def _ours(event) -> bool:
    return (event.data or {}).get("dispatcher") in _KERNELS


# ---------------------------------------------------------------------------------------------- numba
_njit = None
_Cache = None
if ENABLED:
    try:  # pragma: no cover - depends on the environment
        import numba
        from numba import njit as _njit
        from numba.core import caching as _caching, event as _event

        numba.config.CACHE_DIR = _cache_dir()

        class _PackageLocator(_caching._CacheLocator):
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

        class _Impl(_caching.FunctionCache._impl_class):
            _locator_classes = [_PackageLocator, *_caching.FunctionCache._impl_class._locator_classes]

        class _Cache(_caching.FunctionCache):
            """numba's per-function cache that never fails a run: a damaged entry is removed and compiled again,
            an unwritable cache is skipped."""

            _impl_class = _Impl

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
                base = os.path.join(self.cache_path, self._impl.filename_base)
                for f in [base + ".nbi", *glob.glob(glob.escape(base) + ".*.nbc")]:
                    with contextlib.suppress(OSError):
                        os.remove(f)

        _listen_for_compiles(_event)
    except Exception:  # numba missing or broken: fall back to pure Python
        _njit = None
        ENABLED = False


def kernel(fn=None, *, inline: bool = False, counted: bool = True):
    """Compile ``fn`` with numba (cached on disk) when available, else return it unchanged. ``inline``: numba
    copies the function into each kernel that calls it (``@kernel(inline=True)``).

    ``counted=False``: no reference counting of the arrays it handles (numba's ``_nrt=False``; the kernels it calls
    are compiled the same way, so mark them too), for a kernel that allocates no array (its scratch comes from
    :func:`scratch6` / :func:`scratch66` or its caller), returns none and keeps none beyond the call. A right-hand
    side handles some twenty arrays (the control, the workspace, views of the state) on four levels of calls, and
    each counted one costs two atomic operations per level: about 200 per evaluation (counted with gdb), most of its
    time: uncounted, a GSH right-hand side takes 0.67 µs instead of 1.81, a vw one 0.65 instead of 1.56."""
    if fn is None:
        return lambda f: kernel(f, inline=inline, counted=counted)
    if _njit is None:
        return fn
    options = {} if counted or not _UNCOUNTED else {"_nrt": False}
    disp = _njit(nogil=True, error_model="numpy", inline="always" if inline else "never", **options)(fn)
    disp._cache = _Cache(fn)  # what cache=True does, with the cache above
    _KERNELS.add(disp)
    return disp


def is_compiled(fn) -> bool:
    """Whether ``fn`` (a kernel) has machine code in this process (always true on the Python path). Remembered once
    true (a dispatcher keeps its machine code; asking numba costs tens of µs, every run asks)."""
    if _njit is None or fn in _LOADED:
        return True
    if fn.signatures:
        _LOADED.add(fn)
        return True
    return False


def compile_for(fn, args) -> None:
    """Compile ``fn`` for the types of ``args`` (or load it from the disk cache) without running it."""
    if _njit is not None:
        fn.compile(tuple(numba.typeof(a) for a in args))


def backend() -> str:
    """'numba' or 'python': which path the kernels run on in this process."""
    return "numba" if _njit is not None else "python"


# ---------------------------------------------------------------------------------------------- stack scratch
_UNCOUNTED = True  # kernel(counted=False) is honoured (the stack scratch below could be made)
def _stack_array(shape):
    """A kernel's scratch float array of the fixed ``shape`` on its own stack frame (no allocation, no reference
    count; valid until the kernel returns: never return it or keep it). Called from Python (the pure-Python path,
    a kernel's ``py_func``) it is ``np.empty(shape)``."""
    import numpy as np

    def scratch():
        return np.empty(shape)

    if _njit is None:
        return scratch
    try:  # numba's internals: where they moved, the kernels count references and allocate their scratch
        from numba import types
        from numba.core import cgutils
        from numba.core.extending import _Intrinsic
        from numba.np.arrayobj import make_array, populate_array
    except ImportError:
        global _UNCOUNTED
        _UNCOUNTED = False
        return _njit(inline="always")(scratch)

    class StackArray(_Intrinsic):
        """numba's intrinsic, callable from Python too (a kernel's ``py_func``)."""

        def __call__(self):
            return self._defn.python()

    aty = types.Array(types.float64, len(shape), "C")
    size, strides = 1, []
    for n in reversed(shape):
        strides.insert(0, 8 * size)
        size *= n

    def on_stack(typingctx):
        def codegen(context, builder, signature, args):
            data = cgutils.alloca_once(builder, context.get_value_type(types.float64), size=size)
            ary = make_array(aty)(context, builder)
            const = [[context.get_constant(types.intp, v) for v in vals] for vals in (shape, strides)]
            populate_array(ary, data=data, shape=cgutils.pack_array(builder, const[0]),
                           strides=cgutils.pack_array(builder, const[1]),
                           itemsize=context.get_constant(types.intp, 8), meminfo=None)
            return ary._getvalue()

        return aty(), codegen

    on_stack.python = scratch
    stack_array = StackArray(f"scratch{''.join(map(str, shape))}", on_stack)
    stack_array._register()
    return stack_array


scratch6 = _stack_array((6,))  #: ``scratch6()``: a 6-vector of scratch in a kernel (uninitialised)
scratch66 = _stack_array((6, 6))  #: ``scratch66()``: a 6x6 matrix of scratch in a kernel (uninitialised)
