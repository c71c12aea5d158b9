"""numba's cache of a kernel group is dropped when any source of the group changes."""

from __future__ import annotations

from pathlib import Path

from runtime.planning.jit_cache import KERNEL_SOURCES, STAMP_NAME, drop_stale_caches


def _group(tmp_path):
    """Two modules, the second calling the first, with cache files for both and a stranger."""
    sources = []
    for name in ("callee", "caller"):
        path = tmp_path / f"{name}.py"
        path.write_text(f"# {name}\n")
        sources.append(path)
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    for name in ("callee.f-1.py311.nbi", "callee.f-1.py311.1.nbc", "caller.g-3.py311.nbi",
                 "other.h-1.py311.nbi"):
        (cache / name).write_bytes(b"x")
    return sources, cache


def test_a_changed_callee_drops_its_callers_cache_too(tmp_path):
    sources, cache = _group(tmp_path)
    assert drop_stale_caches(sources) == 3  # no fingerprint yet: the group's files go
    assert sorted(p.name for p in cache.iterdir()) == ["other.h-1.py311.nbi", STAMP_NAME]
    (cache / "caller.g-3.py311.nbi").write_bytes(b"compiled again")
    assert drop_stale_caches(sources) == 0  # unchanged sources: the cache stays
    sources[0].write_text("# callee, edited\n")  # only the callee's file changes
    assert drop_stale_caches(sources) == 1
    assert not (cache / "caller.g-3.py311.nbi").exists()
    assert (cache / "other.h-1.py311.nbi").exists()  # another module's cache is not touched


def test_the_planning_group_names_every_module_with_compiled_kernels():
    """Every module whose numba functions the planning kernels can reach is in the group."""
    import importlib
    import pkgutil

    import runtime.planning

    names = ["runtime.angles", "runtime.capability"] + [
        f"runtime.planning.{m.name}" for m in pkgutil.iter_modules(runtime.planning.__path__)]
    compiled = set()
    for name in names:
        module = importlib.import_module(name)
        if any(hasattr(f, "targetoptions") and f.py_func.__module__ == name
               for f in vars(module).values()):
            compiled.add(Path(module.__file__).resolve())
    assert compiled and compiled <= set(KERNEL_SOURCES)
    assert all(p.is_file() for p in KERNEL_SOURCES)
