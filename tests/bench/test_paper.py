"""``afford bench paper``: its plan, its estimate, and a miniature run on the reporting seeds.

Tiny networks trained for 2 epochs cannot solve a task: these tests check the machinery
(which cells, on which seeds, into which files, resumed from the cache), not the method.
"""

import json

import pytest

from afford.bench import paper
from afford.bench.engine.seed_ranges import REPORT_SEED0
from afford.bench.paper import PaperConfig
from afford.errors import InputError


def test_the_full_paper_set_plans_every_table_once(tmp_path, tiny):
    config = PaperConfig(settings=tiny(tmp_path / "cache", tmp_path / "out", episodes=20, seed0=REPORT_SEED0),
                         dry_run=True)
    parts = {p.name: p for p in paper.parts(config)}
    assert list(parts) == ["table1", "seeds", "sample_efficiency", "failure_modes", "robustness", "intra_category",
                           "disturbance", "moving_base"]  # every part the README reports
    assert len(parts["table1"].cells) == 11 * 5 * 2  # every row x every frame x ind, ood
    assert len(parts["seeds"].cells) == 7 * 3 * 2  # T1-T7 x three training seeds x ind, ood
    assert len(parts["sample_efficiency"].cells) == 2 * 4 * 2
    assert len(parts["robustness"].cells) == 11 * 5 * 4  # the sets and, beside them, Table 1's ind cells
    every = [c for p in parts.values() for c in p.cells]
    assert {c.seed0 for c in every} == {REPORT_SEED0}
    assert {c.layout for c in parts["robustness"].cells} == {"ind", "start_noise", "yaw_extrap", "sector"}
    _, plan, estimate = paper.plan(config)
    # shared cells counted once: seed 0 of the seeds part is Table 1's oriented base rows,
    # failure modes are Table 1's cup rearrangement cells, sample efficiency's 10 demos too
    # robustness's ind cells are Table 1's; 10 unseen cups and 3 teapots, 2 x 2 disturbance, 2 base cells
    assert len(plan.cells) == 110 + (42 - 14) + (16 - 4) + 165 + 13 + 4 + 2
    assert plan.cached == [] and plan.episodes == 20 * (len(plan.cells) - 13) + 5 * 13  # unseen objects: 5 each
    # 7 sub-tasks x 5 frames, 2 more training seeds of the oriented 7, 3 more counts x T1, T2 x 2 frames
    assert len(plan.trainings) == 35 + 14 + 12
    assert len(plan.recordings) == 7 and plan.recordings[(("T1",), 0, 0, (), 0)] == 50
    assert estimate.total_s > 0 and set(estimate.wall_s) == {"record", "train", "evaluate"}
    text = "\n".join(paper.describe(*paper.plan(config)[:2], estimate, config))
    assert "500000-500019 (reporting seeds)" in text and "estimated wall time on 1 worker" in text
    assert "derived from:" in text


def test_the_disturbance_part_measures_both_of_the_papers_disturbances(tmp_path, tiny):
    config = PaperConfig(parts=("disturbance",), settings=tiny(tmp_path, tmp_path, seed0=REPORT_SEED0))
    (part,) = paper.parts(config)
    kinds = [(c.tasks, c.disturbance and c.disturbance.subtask) for c in part.cells]
    # each undisturbed, then disturbed: T1's cup turned back within cup rearrangement, T2's saucer pushed
    assert kinds == [(("T1", "T2"), None), (("T1", "T2"), "T1"), (("T2",), None), (("T2",), "T2")]


def test_the_paper_refuses_other_seeds_and_unknown_parts(tmp_path, tiny):
    with pytest.raises(InputError, match="reporting seeds"):
        PaperConfig(settings=tiny(tmp_path, tmp_path))  # the development seeds
    with pytest.raises(InputError, match="unknown part"):
        PaperConfig(parts=("table2",), settings=tiny(tmp_path, tmp_path, seed0=REPORT_SEED0))


def test_estimate_uses_the_cache_checkpoints_and_cells(tmp_path):
    from afford.bench.engine.cells import Cell
    from afford.bench.engine.plan import estimate, make_plan, read_references, schedule

    assert schedule([4, 3, 3, 2], 2) == 6 and schedule([5, 1], 4) == 5
    cache = tmp_path / "cache"
    policy = cache / "policies" / "T2-oriented-10demos-fast-s0" / "checkpoint"
    policy.mkdir(parents=True)
    from afford.policy import get_preset

    fast = get_preset("fast")
    network = {"action_dim": 11, "cond_dim": 32, "denoiser": "unet", "horizon": 16, "width": 512, "blocks": 3,
               "down_dims": [32, 64], "step_embed_dim": 64, "kernel_size": 5, "n_groups": 8}
    (policy / "config.json").write_text(json.dumps({
        "task": "T2", "step": 1000, "train_seconds": 100.0, "complete": True, "demos": 10, "num_windows": 6000,
        "network": network, "train": {"batch_size": 64, "data": {"noise_copies": 5}}}))
    (cache / "cells").mkdir()
    (cache / "cells" / "x.json").write_text(json.dumps({
        "cell": {"tasks": ["T2"], "representation": "oriented"}, "wall_s": 40.0, "episodes": 20}))
    # an image policy's checkpoint times its encoders too: it must not time the state policies' steps
    image = cache / "policies" / "T2-image-10demos-image-s0" / "checkpoint"
    image.mkdir(parents=True)
    (image / "config.json").write_text(json.dumps({
        "task": "T2", "step": 1000, "train_seconds": 600.0, "complete": True, "demos": 10, "num_windows": 6000,
        "network": {**network, "cond_dim": 276}, "train": {"batch_size": 64, "data": {"noise_copies": 5}},
        "vision": {"cameras": ["front", "wrist"], "image_size": [48, 64]}}))
    refs = read_references([cache, tmp_path / "absent"])
    assert refs.trainings == 1 and refs.cells == 1 and refs.caches == [str(cache)]
    cell = Cell(("T2",), "oriented", 10, "ind", 20)
    est = estimate(make_plan(cache, [cell]), refs, workers=1)
    # 100 windows a demonstration x 10 x 6 copies / 64 a batch -> 94 steps an epoch, 0.1 s a step
    assert est.core_s["train"] == pytest.approx(fast.epochs * 94 * 0.1, rel=1e-6)
    assert est.core_s["evaluate"] == pytest.approx(40.0)
    assert est.core_s["record"] == pytest.approx(10.0)
    assert any("same tasks and frame" in s for s in est.sources)


@pytest.mark.slow
def test_miniature_paper_runs_on_the_reporting_seeds_and_resumes(tmp_path, tiny, capsys):
    cache, out = tmp_path / "cache", tmp_path / "paper"
    config = PaperConfig(parts=("table1", "seeds", "robustness"), tasks=("T2",), reprs=("oriented",),
                         robustness_reprs=("oriented",), seeds=(0, 1), demos=2,
                         settings=tiny(cache, out, seed0=REPORT_SEED0))
    lines = []
    written = paper.run(config, say=lines.append)
    assert lines[0].startswith("afford bench paper: 3 parts, evaluation seeds 500000-500000 (reporting seeds)")
    assert "cells: 7 (0 cached, 7 to evaluate: 7 episodes)" in lines
    assert {p.relative_to(out).as_posix() for p in written} == {
        "table1/table1.md", "seeds/seeds.md", "robustness/robustness.md", "paper.md"}
    for part, n in (("table1", 2), ("seeds", 4), ("robustness", 4)):  # robustness: ind (Table 1's) + 3 sets
        md = (out / part / f"{part}.md").read_text()
        assert "- evaluation seeds: 500000-500000 (reporting seeds" in md
        index = json.loads((out / part / "cells" / "index.json").read_text())
        assert len(index[part]) == n
        for key in index[part]:
            record = json.loads((out / part / "cells" / f"{key}.json").read_text())
            assert [o["seed"] for o in record["outcomes"]] == [REPORT_SEED0]
            assert record["provenance"]["scope"] == "evaluation" and "progress" not in record
    summary = (out / "paper.md").read_text()
    assert "evaluation seeds: 500000-500000 (reporting seeds, 7 cells)" in summary
    assert not (out / "cells").exists()  # the summary keeps no second copy of the parts' cells
    # a rerun plans nothing new and writes the same tables
    before = (out / "seeds" / "seeds.csv").read_text()
    lines.clear()
    paper.run(PaperConfig(**{**config.__dict__, "dry_run": True}), say=lines.append)
    assert "cells: 7 (7 cached, 0 to evaluate: 0 episodes)" in lines
    assert "trainings: 0 policies to train (0 the cells need are trained already)" in lines
    paper.run(config, say=lines.append)
    assert (out / "seeds" / "seeds.csv").read_text() == before


def test_without_references_each_frame_is_timed_by_its_own_fallback(tmp_path):
    from afford.bench.engine.cells import Cell
    from afford.bench.engine.plan import FALLBACK, References, estimate, make_plan

    def timed(repr_, preset="fast"):
        est = estimate(make_plan(tmp_path, [Cell(("T7",), repr_, 10, "ind", 20, preset=preset)]), References(), 1)
        return est.core_s["evaluate"], " ".join(est.sources)

    per_frame = FALLBACK["eval_s_per_episode"]["T7"]
    assert per_frame["global"] > per_frame["oriented"]  # a frame that fails more runs to its time limits
    for repr_ in ("oriented", "global"):
        seconds, sources = timed(repr_)
        assert seconds == pytest.approx(20 * per_frame[repr_]) and "the same tasks and frame" in sources
    seconds, sources = timed("image", "image")  # no fallback of its own: the oriented frame's, and it says so
    assert seconds == pytest.approx(20 * per_frame["oriented"]) and "the oriented frame's" in sources


def test_an_episode_is_timed_from_the_nearest_reference_there_is():
    from collections import Counter

    from afford.bench.engine.cells import Cell
    from afford.bench.engine.plan import FALLBACK, References, evaluation_seconds

    refs = References(eval_s={("T1", "global"): [2.0, 4.0], ("T1", "oriented"): [1.0]})
    notes = Counter()
    assert evaluation_seconds(Cell(("T1",), "oriented", 10, "ind", 2), refs, notes) == 2.0
    assert evaluation_seconds(Cell(("T1",), "affordance", 10, "ind", 2), refs, notes) == 2 * 2.0  # median of T1's
    fallback = FALLBACK["eval_s_per_episode"]["T2"]
    assert evaluation_seconds(Cell(("T2",), "global", 10, "ind", 1), refs, notes) == fallback["global"]
    assert notes == Counter({"eval same frame": 1, "eval other frame": 1, "fallback eval": 1})
    # a composite no reference ran: its rows summed, each from its own nearest reference
    unseen = ("T2", "T3", "T4")
    assert "+".join(unseen) not in FALLBACK["eval_s_per_episode"]
    per_episode = sum(FALLBACK["eval_s_per_episode"][t]["oriented"] for t in unseen)
    assert evaluation_seconds(Cell(unseen, "oriented", 10, "ind", 3), refs, notes) == pytest.approx(3 * per_episode)
    assert notes["eval sum of rows"] == 1
