"""Helpers the benchmarks share (fault trials, process CPU sampling, run verdicts, ...).

Not benchmarks themselves: they print no figures of their own; ``make bench`` runs
``bench/*.py`` only. The scripts import them as ``support.NAME`` (``bench/`` is the
first entry of ``sys.path`` when a script runs), the tests as ``bench.support.NAME``.
"""
