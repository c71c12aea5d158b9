"""The numba wrapper under its old name, for ``runtime.mapping.fusion``: use ``runtime.jit``."""

from runtime.jit import HAVE_NUMBA, njit, python_version

__all__ = ["HAVE_NUMBA", "njit", "python_version"]
