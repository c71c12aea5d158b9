"""The codec benchmark under its DESIGN 4.4 name: ``python bench/protocol.py [--quick]``.

The benchmark itself is ``bench/codec.py`` (the same options and last-line JSON:
``depth_frame_codec_median_us``, ``plan_codec_median_us``). This file keeps the
name the fixed contract gives it. Run as a script, its own directory is the
first entry of ``sys.path``, where this file would shadow the ``protocol``
package that the benchmark measures: that entry is dropped first, here and
nowhere else.
"""

import os
import runpy
import sys

_BENCH_DIR = os.path.dirname(os.path.abspath(__file__))

if __name__ == "__main__":
    sys.path[:] = [entry for entry in sys.path
                   if os.path.abspath(entry or os.curdir) != _BENCH_DIR]
    runpy.run_path(os.path.join(_BENCH_DIR, "codec.py"), run_name="__main__")
