"""The C allocator's handling of freed memory, which decides much of a matcher's time on some machines.

A 640 × 480 match makes and frees dozens of full-size float32 images (1.2 MB each) in OpenCV, numpy and
the compiled kernels. glibc's malloc returns a freed block that large, or a heap top that large, to the
operating system, and a later image of that size faults its pages in again, zeroed: thousands of page
faults a :func:`binpick.prism.match` call, where StereoBM, whose buffers live in its matcher, faults
a few dozen times. Asking malloc to keep what it frees takes the faults to none.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

__all__ = ["DISABLE_VARIABLE", "keep_freed_memory"]

DISABLE_VARIABLE = "BINPICK_MALLOC_DEFAULTS"
# glibc's mallopt parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
# Blocks up to 32 MB (glibc's largest mmap threshold on 64-bit) come from the heap, and up to 256 MB
# freed at its top stays there, so a match's temporaries are made in memory already paged in.
_MMAP_BYTES = 32 * 1024 * 1024
_TRIM_BYTES = 256 * 1024 * 1024


def keep_freed_memory() -> bool:
    """Ask glibc's malloc to keep freed memory for reuse rather than return it to the system.

    Sets ``M_MMAP_THRESHOLD`` to 32 MB and ``M_TRIM_THRESHOLD`` to 256 MB with ``mallopt``, for the
    whole process (the same as the environment variables ``MALLOC_MMAP_THRESHOLD_=33554432
    MALLOC_TRIM_THRESHOLD_=268435456``). The process then keeps up to 256 MB of freed memory it would
    otherwise give back. ``binpick``'s command line calls it at start unless the environment variable
    ``BINPICK_MALLOC_DEFAULTS`` is set; a program calling :func:`binpick.prism.match` in a loop gains
    the same by calling it once.

    Returns
    -------
    bool
        True if both settings took; False where the C library is not glibc (macOS, Windows, musl) or
        refused them.
    """
    name = ctypes.util.find_library("c")
    if name is None or os.name != "posix":
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_BYTES)) and bool(mallopt(_M_TRIM_THRESHOLD, _TRIM_BYTES))
