"""``afford bench recipe``: the variants it trains, the plateau pick, and a miniature run."""

import csv
import json
from dataclasses import replace

import numpy as np
import pytest

from afford.bench.recipe import RecipeConfig, Variant, cheapest_at_plateau, run, variants
from afford.cli.bench import parse_config
from afford.policy import get_preset


def test_every_preset_at_every_budget_then_one_factor_at_a_time_around_the_first():
    preset_epochs = get_preset("cpu").epochs  # a budget equal to the preset's is the preset itself
    found = variants(["cpu", "fast"], budgets=[50, preset_epochs], widths=[(64, 128), (32, 64)],
                     obs_horizons=[2, 3], executes=[8, 14], margins=[0.2, 0.5])
    assert [v.label for v in found] == ["cpu preset", "cpu 50 epochs", "fast preset", "fast 50 epochs",
                                        "fast 120 epochs", "cpu widths 32x64", "cpu obs history 3", "cpu execute 14", "cpu margin 0.5"]
    assert found[1] == Variant("cpu 50 epochs", "cpu", epochs=50)
    assert found[3] == Variant("fast 50 epochs", "fast", epochs=50)
    assert found[6].overrides == (("data.obs_horizon", 3),) and found[6].preset == "cpu"
    assert [v.label for v in variants(["fast"], budgets=[get_preset("fast").epochs])] == ["fast preset"]


def test_cheapest_variant_within_the_best_ones_interval():
    rows = [{"variant": "big", "train_s": 600, "successes": 19, "episodes": 20},
            {"variant": "mid", "train_s": 300, "successes": 17, "episodes": 20},
            {"variant": "small", "train_s": 100, "successes": 8, "episodes": 20}]
    assert cheapest_at_plateau(rows)["variant"] == "mid"  # 17/20 is above 19/20's lower bound (0.76)
    rows[1]["successes"] = 14
    assert cheapest_at_plateau(rows)["variant"] == "big"


@pytest.mark.slow
def test_miniature_recipe_bench(tmp_path, tiny):
    cache = tmp_path / "cache"
    argv = ["recipe", "--tasks", "T1", "--layouts", "ind", "--demos", "2", "--presets", "cpu,fast",
            "--budgets", "1", "--widths", "8x16", "--obs-horizons", "3", "--executes", "14", "--margins", "0.2"]
    config = replace(parse_config(argv), settings=tiny(cache, tmp_path))
    assert config == RecipeConfig(("T1",), demos=2, layouts=("ind",), presets=("cpu", "fast"), budgets=(1,),
                                  widths=((8, 16),), obs_horizons=(3,), executes=(14,), margins=(0.2,),
                                  settings=tiny(cache, tmp_path))
    assert run(config) == tmp_path / "recipe.md"
    rows = list(csv.reader((tmp_path / "recipe.csv").open()))
    assert rows[0] == ["Sub-task", "Variant", "Train min", "Steps", "GFLOP a step", "Training TFLOP",
                       "Success (ind)"]
    assert [r[1] for r in rows[1:]] == ["cpu preset", "cpu 1 epochs", "fast preset", "fast 1 epochs",
                                        "cpu widths 8x16", "cpu obs history 3", "cpu execute 14"]
    assert all(float(r[2]) >= 0 for r in rows[1:]) and all(r[6].endswith("/1)") for r in rows[1:])
    # The arithmetic is the steps the checkpoint took times one step's GFLOP.
    assert all(int(r[3]) >= 1 and np.isclose(float(r[5]), int(r[3]) * float(r[4]) / 1e3, atol=0.05)
               for r in rows[1:])
    assert "cheapest variant at the plateau" in (tmp_path / "recipe.md").read_text()
    assert (tmp_path / "recipe_ind.png").stat().st_size > 1000
    # The recipe fields reached the checkpoints: another history, another chunk execution.
    configs = [json.loads(p.read_text()) for p in (cache / "policies").glob("*/checkpoint/config.json")]
    assert sorted(c["obs_horizon"] for c in configs) == [2, 2, 2, 2, 2, 2, 3]
    assert sorted(c["action_execute"] for c in configs) == [8, 8, 8, 8, 8, 8, 14]
    assert sorted(c["network"]["down_dims"][0] for c in configs) == [8] + [16] * 6  # both presets are U-Nets
    assert sorted(c["preset"] for c in configs) == ["cpu"] * 5 + ["fast"] * 2
