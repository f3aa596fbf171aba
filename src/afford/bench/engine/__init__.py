"""The record -> train -> evaluate engine under every experiment.

* :mod:`~afford.bench.engine.cells`: a :class:`Cell` (one entry of a results table) and
  :func:`run_cells`, which records, trains and evaluates many in parallel, resumably;
* :mod:`~afford.bench.engine.pipeline`: the cached recordings and trained policies
  (:class:`PolicyRecipe`) a cell needs;
* :mod:`~afford.bench.engine.provenance`: where each cached artefact came from, and when
  it is stale;
* :mod:`~afford.bench.engine.results`: a results file (:class:`ResultTable`) that names the
  command, machine and commits of its numbers; :mod:`~afford.bench.engine.stats`: Wilson
  intervals;
* :mod:`~afford.bench.engine.hooks`: the world manipulations a cell may apply
  (:class:`Disturbance`, :class:`BaseMotion`).

The engine imports no experiment (``tests/test_architecture.py`` keeps it so): the
experiments in ``afford.bench`` are functions over typed configs that build cells and
tables from it.
"""
