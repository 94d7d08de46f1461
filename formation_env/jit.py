"""One numba helper shared by the env's kernels and the controllers' batched kernels.

It lives below :mod:`formation_env.geometry` and :mod:`formation_env.kernels` (both
compile kernels with it) so that neither imports the other for it.
"""

from __future__ import annotations

import types

import numba as nb

__all__ = ["CONTROLLER_PARALLEL_MIN", "serial_and_parallel"]

#: The controllers' compiled kernels (the DES experts' percepts and speed governor)
#: run thread-parallel from this many robots on (the team layer, whose cost is per
#: world and far higher, has its own threshold). Each takes well under a
#: millisecond serial at a few hundred robots, less than a parallel launch can cost:
#: it wakes the worker threads and waits for them at a barrier, which on a machine
#: whose cores are busy (OpenMP's spinning workers competing with other processes)
#: takes up to tens of milliseconds.
CONTROLLER_PARALLEL_MIN = 4096


def serial_and_parallel(py_func):
    """Compile one kernel twice: serial, and thread-parallel (``prange`` over robots).

    numba's on-disk cache names its entries by the function's qualified name, not by
    its compile flags: two compilations of one function object with ``cache=True``
    share an entry, and whichever compiled first is loaded for both. The parallel one
    is therefore compiled from a copy of the function under its own name.

    Returns:
        ``(serial, parallel)`` dispatchers.
    """
    clone = types.FunctionType(
        py_func.__code__, py_func.__globals__, py_func.__name__ + "_parallel",
        py_func.__defaults__, py_func.__closure__,
    )  # fmt: skip
    clone.__qualname__ = py_func.__qualname__ + "_parallel"
    clone.__doc__ = py_func.__doc__
    return nb.njit(cache=True)(py_func), nb.njit(cache=True, parallel=True)(clone)
