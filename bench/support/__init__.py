"""Helpers the benchmarks share (fault trials, process CPU sampling, run verdicts, ...).

Not benchmarks themselves: they print no figures of their own; ``make bench`` runs
``bench/*.py`` only. Scripts that put the checkout on ``sys.path`` (faults.py,
robustness.py, which the tests also load) import them as ``bench.support.NAME``, the
others as ``support.NAME`` (``bench/`` is the first entry of ``sys.path`` when a
script runs); inside, they import each other relatively.
"""
