"""Keep numba's on-disk cache of the planning kernels consistent with their sources.

numba (``cache=True``) keys a function's cached machine code on its own source
file only. A kernel that calls a compiled function from another module (the
tree growth in ``rrt_kernels`` inlines ``feasibility_kernels.check_transition``,
which calls ``terrain_kernels``; both searches inline
``runtime.capability.step_violation``, ``step_cost`` and
``runtime.angles.wrap_angle``) keeps
its old code when only the callee's file changes: after an update the planner
would silently run the previous R1-R3. So the caches of the whole group are
dropped together whenever any of its sources differs from the fingerprint
stored beside them.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

_RUNTIME = Path(__file__).resolve().parent.parent
KERNEL_SOURCES = (  # every module whose compiled functions the planning kernels call
    _RUNTIME / "angles.py",
    _RUNTIME / "capability.py",
    _RUNTIME / "planning" / "dial_kernels.py",
    _RUNTIME / "planning" / "foot_bound_kernels.py",
    _RUNTIME / "planning" / "tree_kernels.py",
    _RUNTIME / "planning" / "terrain_kernels.py",
    _RUNTIME / "planning" / "feasibility_kernels.py",
    _RUNTIME / "planning" / "lattice_kernels.py",
    _RUNTIME / "planning" / "step_cost.py",
    _RUNTIME / "planning" / "rrt_kernels.py",
    _RUNTIME / "planning" / "astar_kernels.py",
)
STAMP_NAME = "planning-kernels.sha256"


def sources_fingerprint(sources: Iterable[Path]) -> str:
    """SHA-256 over the sources' names and contents."""
    digest = hashlib.sha256()
    for path in sources:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def drop_stale_caches(sources: Iterable[Path] = KERNEL_SOURCES) -> int:
    """Remove the numba cache files of ``sources`` if any source changed; returns how many.

    The cache files live in each source's ``__pycache__`` (``<module>.<function>-*.nbi``
    and ``.nbc``); the fingerprint of the sources is kept in every one of those
    directories. A directory that cannot be written is left alone (numba then
    does not cache there either).
    """
    sources = tuple(sources)
    fingerprint = sources_fingerprint(sources)
    removed = 0
    for cache_dir in sorted({path.parent / "__pycache__" for path in sources}):
        stamp = cache_dir / STAMP_NAME
        try:
            if stamp.is_file() and stamp.read_text().strip() == fingerprint:
                continue
            modules = {path.stem for path in sources if path.parent / "__pycache__" == cache_dir}
            for entry in cache_dir.glob("*.nb[ic]"):
                if entry.name.split(".", 1)[0] in modules:
                    entry.unlink(missing_ok=True)
                    removed += 1
            cache_dir.mkdir(exist_ok=True)
            stamp.write_text(fingerprint + "\n")
        except OSError:
            continue
    return removed
