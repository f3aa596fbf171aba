"""What the bench tests share: tiny networks trained for 2 epochs on no noisy copies.

They check the machinery (recording, training, composition, caching, result files), not
the method: such policies cannot solve a task.
"""

import pytest

# Extra TrainConfig fields of the tiny networks (a U-Net's and an MLP's).
TINY_OVERRIDES = (("down_dims", (16, 32)), ("step_embed_dim", 16), ("n_groups", 4), ("width", 32), ("blocks", 1),
                  ("checkpoint_every", 1))


@pytest.fixture
def tiny_overrides():
    return TINY_OVERRIDES


@pytest.fixture
def tiny():
    """``tiny(cache, out, episodes=1, **changes)``: the experiments' Settings for a miniature
    run (one worker, tiny networks, 2 epochs, no noisy copies)."""
    from afford.bench.common import Settings

    def make(cache, out, episodes: int = 1, **changes) -> Settings:
        fields = {"episodes": episodes, "cache": str(cache), "out": str(out), "workers": 1, "epochs": 2,
                  "noise_copies": 0, "overrides": TINY_OVERRIDES, **changes}
        return Settings(**fields)

    return make
