"""The codec benchmark under its DESIGN 4.4 name: ``python bench/protocol.py [--quick]``.

The benchmark itself is ``bench/codec.py`` (the same options and last-line JSON:
``depth_frame_codec_median_us``, ``plan_codec_median_us``); this file keeps the
name the fixed contract gives it.

Why the second branch: a script run as ``python bench/NAME.py`` has ``bench/``
first on ``sys.path``, so its ``import protocol`` finds this file before the
``protocol`` package. Imported under that name, this module hands over to the
package: it imports the real one with ``bench/`` left out of the path for that
one import, and puts it in ``sys.modules`` in its own place (the import
statement returns what ``sys.modules`` holds). The bench scripts need no
``sys.path`` work of their own.
"""

import importlib
import os
import runpy
import sys

_BENCH_DIR = os.path.dirname(os.path.abspath(__file__))

if __name__ == "__main__":
    runpy.run_path(os.path.join(_BENCH_DIR, "codec.py"), run_name="__main__")
else:
    _saved_path = sys.path[:]
    sys.path[:] = [entry for entry in sys.path
                   if os.path.abspath(entry or os.curdir) != _BENCH_DIR]
    try:
        del sys.modules[__name__]
        _package = importlib.import_module("protocol")
    finally:
        sys.path[:] = _saved_path
    sys.modules[__name__] = _package
