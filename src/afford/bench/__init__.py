"""Experiments and micro-benchmarks behind ``afford bench <name>``.

Each bench module exposes ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``
and is listed in ``afford.cli.bench.BENCH_MODULES``; heavy imports stay inside ``run``.
"""
