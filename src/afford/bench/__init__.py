"""Experiments and micro-benchmarks behind ``afford bench <name>``.

A module that is a bench sub-command exposes ``NAME``, ``HELP``, ``add_arguments(parser)``
and ``run(args) -> int`` and is listed in ``afford.cli.bench.BENCH_MODULES``; heavy imports
stay inside ``run``. Other modules here are helpers shared by the experiments.
"""
