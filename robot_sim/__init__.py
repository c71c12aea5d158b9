"""Simulated NAO v5 and ASUS Xtion Pro in a World of Stairs (pybullet).

pybullet prints a "build time" banner on stderr when first imported, which
would break the one-line errors of the command line; it is imported here once,
with stderr silenced for the duration of the import only (later imports are
the cached module).
"""

import os as _os


def _import_pybullet_quietly() -> None:
    saved = _os.dup(2)
    devnull = _os.open(_os.devnull, _os.O_WRONLY)
    try:
        _os.dup2(devnull, 2)
        import pybullet  # noqa: F401
    finally:
        _os.dup2(saved, 2)
        _os.close(saved)
        _os.close(devnull)


_import_pybullet_quietly()
