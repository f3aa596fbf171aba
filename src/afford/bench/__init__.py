"""The experiments behind ``afford bench <name>``, and the engine beneath them.

Each experiment module (``table1``, ``seeds``, ``sample_efficiency``, ...) is a function
over a typed config: a frozen dataclass (``Table1Config``; the settings every cell-running
experiment shares are ``common.Settings``) and ``run(config)``, which builds its cells,
runs them through the engine and writes its results files, returning their paths. None
of them knows the command line: ``afford.cli.bench`` parses argv into these configs.

``afford.bench.engine`` is the record -> train -> evaluate machinery (cells, their cache
and provenance, results files); it imports no experiment.
"""
