"""The project's one numba wrapper: ``njit`` compiles with numba when it is installed.

Kernels (mapping, planning, the capability rule, angles) are written in the
subset of Python that numba compiles, so the very same source runs uncompiled
(``kernel.py_func`` under numba, the function itself without it): that
uncompiled run is the readable reference the tests and benchmarks compare
against. Compiled kernels are cached on disk (``cache=True``) so a new process
does not recompile them, and release the GIL (``nogil=True``) so the planner's
mapping thread and the visibility clean-up run beside a search or an update.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_numba: Any
try:  # numba is a project dependency; the fallback keeps the pure paths importable
    import numba as _numba
except ImportError:  # pragma: no cover - exercised only without numba
    _numba = None

HAVE_NUMBA = _numba is not None


def njit(func: F) -> F:
    """Compile ``func`` with numba (cached, GIL released) when available."""
    if _numba is None:  # pragma: no cover
        func.py_func = func  # type: ignore[attr-defined]
        return func
    return _numba.njit(cache=True, nogil=True)(func)  # type: ignore[no-any-return,return-value]


def python_version(kernel: Callable[..., Any]) -> Callable[..., Any]:
    """The uncompiled Python source of a kernel made by :func:`njit`."""
    return getattr(kernel, "py_func", kernel)
