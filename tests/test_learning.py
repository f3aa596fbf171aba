"""Learning works: a real training with the default preset (minutes of one core) whose
policy must place the cup on fixed seeds far more often than an untrained or broken one.

Everything else in the suite trains tiny networks for a handful of steps, so a change that
quietly stops policies from learning (a wrong normaliser, a frame encoded the wrong way
round, a sampler that returns noise) would pass it. Here the whole path runs as a user's
does: record ten demonstrations in the simulator, cut windows, train the ``fast`` preset,
compose and evaluate. T2 is the sub-task cheapest to learn (its demonstrations are the
shortest); an untrained policy never puts the cup on the saucer.
"""

import pytest

from afford.bench.engine.cells import Cell, run_cells

TASK = "T2"
# A third of the preset's epochs. Measured on these seeds (3ff8d92, AMD EPYC VM): 1 epoch
# 0/10, 5 epochs 2/10, 30 epochs 10/10 in 51 s; a policy that learns less fails the test.
EPOCHS = 30
EPISODES = 10
SEED0 = 700_000  # evaluation seeds of this test alone
AT_LEAST = 7  # of 10


@pytest.mark.slow
def test_the_default_preset_learns_to_place_the_cup(tmp_path):
    cell = Cell((TASK,), "oriented", demos=10, layout="ind", episodes=EPISODES, epochs=EPOCHS, seed0=SEED0)
    (record,) = run_cells(tmp_path, [cell], workers=1, progress=False)
    outcomes = [e["success"] for e in record["outcomes"]]
    assert len(outcomes) == EPISODES
    assert sum(outcomes) >= AT_LEAST, f"{TASK} learned from 10 demonstrations placed the cup {sum(outcomes)}/" \
                                      f"{EPISODES} times (seeds {SEED0}+); it should reach {AT_LEAST}"
