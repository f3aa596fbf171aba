"""``afford bench`` only parses: its words become the experiments' typed configs."""

import importlib

import pytest

from afford.bench.common import Settings
from afford.bench.engine.hooks import Disturbance
from afford.cli.bench import BENCHES, parse_config
from afford.errors import InputError

CONFIGS = {"afford.bench.table1": "Table1Config", "afford.bench.seeds": "SeedsConfig",
           "afford.bench.sample_efficiency": "SampleEfficiencyConfig",
           "afford.bench.image_baseline": "ImageBaselineConfig",
           "afford.bench.failure_modes": "FailureModesConfig", "afford.bench.frame_variant": "FrameVariantConfig",
           "afford.bench.intra_category": "IntraCategoryConfig", "afford.bench.start_states": "StartStatesConfig",
           "afford.bench.disturbance": "DisturbanceConfig", "afford.bench.moving_base": "MovingBaseConfig",
           "afford.bench.perception": "PerceptionConfig", "afford.bench.recipe": "RecipeConfig",
           "afford.bench.paper": "PaperConfig", "afford.bench.report": "ReportConfig"}


@pytest.mark.parametrize("bench", BENCHES, ids=lambda b: b.module.rsplit(".", 1)[1])
def test_no_words_give_the_experiments_own_defaults(bench):
    """One set of defaults: what the command line offers is what the config holds."""
    module = importlib.import_module(bench.module)
    assert parse_config([module.NAME]) == getattr(module, CONFIGS[bench.module])()


def test_the_words_reach_the_config():
    from afford.bench.disturbance import DisturbanceConfig
    from afford.bench.table1 import Table1Config

    common = ["--episodes", "2", "--cache", "c", "--out", "o", "--workers", "1", "--preset", "cpu", "--epochs", "3",
              "--noise-copies", "0", "--on-jump", "refuse", "--threshold", "0.9", "--allow-dirty", "--reuse-stale",
              "--train-seed", "4"]
    settings = Settings(episodes=2, cache="c", out="o", workers=1, preset="cpu", epochs=3, noise_copies=0,
                        on_jump="refuse", threshold=0.9, allow_dirty=True, reuse_stale=True, train_seed=4)
    assert parse_config(["table1", "--tasks", "T1, cup_rearrangement", "--reprs", "global", "--demos", "4",
                         "--layouts", "ood", *common]) == Table1Config(("T1", "cup_rearrangement"), ("global",), 4,
                                                                       ("ood",), settings)
    config = parse_config(["disturbance", "--subtask", "T2", "--at", "1.5", "--shift", "3,-2", "--turn", "90"])
    assert config == DisturbanceConfig(Disturbance.default("T2", at_s=1.5, shift=(0.03, -0.02), turn_rad=1.5707963267948966,
                                                           undo=False))


def test_a_disturbance_time_limit_reaches_both_cells_of_the_disturbed_sub_task_only():
    from afford.bench import disturbance

    plain, disturbed = disturbance.cells(parse_config(["disturbance", "--time-limit", "90"]))
    assert plain.time_limits == disturbed.time_limits == (("T1", 90.0),)
    assert plain.disturbance is None and disturbed.disturbance is not None
    assert {c.time_limits for c in disturbance.cells(parse_config(["disturbance"]))} == {()}
    with pytest.raises(InputError, match="a time limit is a number of seconds > 0, got 0.0"):
        parse_config(["disturbance", "--time-limit", "0"])


def test_disturbance_redo_every_trains_the_disturbed_sub_task_on_redo_demonstrations():
    from afford.bench import disturbance

    plain, disturbed = disturbance.cells(parse_config(["disturbance", "--redo-every", "4"]))
    assert plain.redo_every == disturbed.redo_every == 4
    assert plain.datasets()["T1"][-1] == 4 and plain.datasets()["T2"][-1] == 0
    with pytest.raises(InputError, match="T2 has no redo demonstration"):
        parse_config(["disturbance", "--subtask", "T2", "--redo-every", "4"])
    with pytest.raises(InputError, match="redo_every must be >= 1"):
        parse_config(["disturbance", "--redo-every", "-2"])


def test_a_config_checks_itself_whoever_builds_it():
    from afford.bench.seeds import SeedsConfig
    from afford.bench.table1 import Table1Config

    with pytest.raises(InputError, match=r"unknown task \['T9'\]"):
        Table1Config(tasks=("T9",))
    with pytest.raises(InputError, match="unknown preset 'huge'"):
        Settings(preset="huge")
    with pytest.raises(InputError, match="training seeds"):
        SeedsConfig(seeds=(-1,))
    with pytest.raises(InputError, match="a training seed is a whole number >= 0, got -1"):
        Settings(train_seed=-1)
    assert Table1Config(tasks=["T1"]).tasks == ("T1",)  # a list from Python becomes a tuple


def test_a_training_seed_trains_every_cell_but_the_seeds_bench_chooses_its_own():
    from afford.bench import seeds, table1

    assert {c.train_seed for c in table1.cells(parse_config(["table1", "--train-seed", "3"]))} == {3}
    assert {c.train_seed for c in seeds.cells(parse_config(["seeds", "--seeds", "0,2"]))} == {0, 2}
    with pytest.raises(InputError, match="a training seed is a whole number >= 0, got -1"):
        parse_config(["table1", "--train-seed", "-1"])
    with pytest.raises(SystemExit):  # the seeds bench has --seeds instead
        parse_config(["seeds", "--train-seed", "3"])


def test_paper_words_become_its_config_on_the_reporting_seeds():
    from afford.bench.engine.seed_ranges import REPORT_SEED0

    config = parse_config(["paper", "--parts", "table1,robustness", "--reprs", "oriented,global", "--seeds", "0,1",
                           "--dry-run", "--timings-from", "/a,/b", "--episodes", "5"])
    assert config.parts == ("table1", "robustness") and config.reprs == ("oriented", "global")
    assert config.seeds == (0, 1) and config.dry_run and config.timings_from == ("/a", "/b")
    assert config.settings.seed0 == REPORT_SEED0 and config.settings.episodes == 5
    assert config.settings.out == "results/paper"
    with pytest.raises(InputError, match="unknown part"):
        parse_config(["paper", "--parts", "table2"])


def test_image_baseline_words_become_its_config():
    from afford.bench.image_baseline import ImageBaselineConfig

    config = parse_config(["image-baseline", "--demos", "30,10", "--layouts", "ind", "--image-preset", "image_resnet",
                           "--oriented-demos", "5", "--budget", "epochs", "--episodes", "3"])
    assert config == ImageBaselineConfig((10, 30), "cup_rearrangement", ("ind",), "image_resnet", 5, "epochs",
                                         Settings(episodes=3))
    with pytest.raises(InputError, match="image encoder"):
        ImageBaselineConfig(image_preset="fast")


def test_paper_robustness_frames_follow_reprs_unless_named():
    narrowed = parse_config(["paper", "--reprs", "oriented,global"])
    assert narrowed.reprs == narrowed.robustness_reprs == ("oriented", "global")
    assert parse_config(["paper", "--reprs", "oriented", "--robustness-reprs", "affordance"]).robustness_reprs \
        == ("affordance",)
