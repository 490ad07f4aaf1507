"""How a gshlab kernel is compiled: numba's options and the stack-scratch intrinsic.

This file is part of the kernel-cache key (:func:`gshlab.jit.cache_key`): what is written here decides the machine
code, so an edit of it starts a fresh cache. It imports numba and is imported only when a process switches to the
compiled kernels (:func:`gshlab.jit.activate`); the choice of when, the cache folder and its checks are
:mod:`gshlab.jit`'s.
"""
from __future__ import annotations

from numba import njit

#: kernel(counted=False) is honoured (the stack scratch below could be made); set by :func:`stack_array`
UNCOUNTED = True


def dispatcher(fn, inline: bool, counted: bool):
    """numba's dispatcher of a kernel (see :func:`gshlab.jit.kernel` for ``inline`` and ``counted``)."""
    options = {} if counted or not UNCOUNTED else {"_nrt": False}
    return njit(nogil=True, error_model="numpy", inline="always" if inline else "never", **options)(fn)


def stack_array(shape: tuple, python):
    """A kernel's scratch float array of the fixed ``shape`` on its own stack frame (no allocation, no reference
    count; valid until the kernel returns: never return it or keep it). Called from Python (a kernel's ``py_func``)
    it is ``python()`` (``np.empty(shape)``)."""
    global UNCOUNTED
    try:  # numba's internals: where they moved, the kernels count references and allocate their scratch
        from numba import types
        from numba.core import cgutils
        from numba.core.extending import _Intrinsic
        from numba.np.arrayobj import make_array, populate_array
    except ImportError:
        UNCOUNTED = False
        return njit(inline="always")(python)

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

    on_stack.python = python
    stack_array = StackArray(f"scratch{''.join(map(str, shape))}", on_stack)
    stack_array._register()
    return stack_array
