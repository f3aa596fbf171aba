"""The world manipulations the disturbance and moving-base benches apply."""

import numpy as np
import pytest

from afford.bench.disturbance import progress_change, progress_dropped
from afford.bench.engine.hooks import BaseMotion, Disturbance
from afford.sim import TeaWorld


def make_disturbance(subtask="T1", **changes):
    return Disturbance.default(subtask, **changes)()


def _yaw(X):
    return float(np.arctan2(X[1, 0], X[0, 0]))


def test_disturbance_moves_and_turns_the_cup_once():
    env = TeaWorld(layout="ind")
    obs = env.reset(seed=3, tasks=("T1",))
    hook = make_disturbance(at_s=0.0, shift=(0.03, -0.03), turn_rad=np.radians(50), undo=False, after_release=False)
    X0 = env.body_pose("cup")
    hook(env, obs)
    obs, _ = env.step(obs.X_WE, 0.0)
    X1 = env.body_pose("cup")
    assert np.linalg.norm(X1[:2, 3] - X0[:2, 3]) > 0.03
    yaw = lambda X: np.arctan2(X[1, 0], X[0, 0])  # noqa: E731
    turn = (yaw(X1) - yaw(X0) + np.pi) % (2 * np.pi) - np.pi
    assert abs(turn - np.radians(50)) < np.radians(3)
    hook(env, obs)  # only once
    np.testing.assert_allclose(env.body_pose("cup")[:3, 3], X1[:3, 3], atol=2e-3)


def test_approach_frame_pushes_the_cup_straight_away_from_the_gripper():
    env = TeaWorld(layout="ind")
    obs = env.reset(seed=3, tasks=("T1",))
    X0 = env.body_pose("cup")
    away = X0[:2, 3] - obs.X_WE[:2, 3]
    make_disturbance(at_s=0.0, shift=(0.05, 0.0), turn_rad=0.0, frame="approach", undo=False,
                     after_release=False)(env, obs)
    env.step(obs.X_WE, 0.0)
    moved = env.body_pose("cup")[:2, 3] - X0[:2, 3]
    assert np.linalg.norm(moved) == pytest.approx(0.05, abs=0.005)
    assert moved @ away / (np.linalg.norm(moved) * np.linalg.norm(away)) > 0.99
    with pytest.raises(ValueError, match="unknown shift frame 'robot'"):
        make_disturbance(frame="robot")


def _turned(env, yaw0):
    return (_yaw(env.body_pose("cup")) - yaw0 + np.pi) % (2 * np.pi) - np.pi


def _scripted_t1(env, seed, hook, until_s):
    """Run the scripted T1 for ``until_s`` seconds, calling ``hook`` every tick."""
    from afford.sim import make_demonstrator

    obs = env.reset(seed=seed, tasks=("T1",))
    yaw0 = _yaw(env.body_pose("cup"))
    demo = make_demonstrator("T1", np.random.default_rng(seed))
    hook(env, obs)
    while obs.t < until_s - 1e-9:
        obs, _ = env.step(*demo.act(obs))
        hook(env, obs)
    return obs, yaw0


def _turned_seed(env):
    """A seed whose scripted T1 turns the cup 40 degrees and lets go of it by 12 s."""
    for seed in range(8):
        env.reset(seed=seed, tasks=("T1",))
        yaw0, free_at = _yaw(env.body_pose("cup")), []

        def watch(env, obs, yaw0=yaw0, free_at=free_at):
            if obs.gripper < 0.5 and env.held is None and abs(_turned(env, yaw0)) > np.radians(40):
                free_at.append(obs.t)

        _scripted_t1(env, seed, watch, 12.0)
        if free_at:
            return seed, free_at[0]
    pytest.fail("no scripted T1 turned the cup 40 degrees and let go of it in 12 s")


def test_t1_disturbance_turns_the_cup_back_once_the_hand_has_let_go():
    """The default T1 disturbance waits until the hand has pinched, turned and let go of
    the cup and risen over its rim, then puts the cup back at its starting yaw and says
    when; while the fingers pinch the cup it is in the hand and left alone."""
    from afford.bench.engine.hooks import CLEAR_ABOVE

    env = TeaWorld(layout="ind")
    seed, free_at = _turned_seed(env)
    hook, seen = Disturbance.default("T1")(), {}

    def watch(env, obs):
        if "obs" in seen and "yaw" not in seen:  # the tick after the cup was moved
            seen["yaw"] = _yaw(env.body_pose("cup"))
        hook(env, obs)
        if hook.disturbed_at is not None and "obs" not in seen:
            seen["obs"] = obs

    _, yaw0 = _scripted_t1(env, seed, watch, 14.0)
    obs = seen["obs"]
    assert hook.disturbed_at == pytest.approx(obs.t) and hook.disturbed_at >= free_at
    assert obs.gripper < 0.5 and obs.X_WE[2, 3] > obs.affordances["cup_center"][2, 3] + CLEAR_ABOVE
    assert abs((seen["yaw"] - yaw0 + np.pi) % (2 * np.pi) - np.pi) < np.radians(5)
    # at a fixed time while the fingers pinch the cup: a human would not yank it out
    closed_at = []
    _scripted_t1(env, seed, lambda e, o: closed_at.append(o.t) if o.gripper > 0.5 else None, free_at)
    pinched = Disturbance.default("T1", after_release=False, at_s=closed_at[-1])()
    _scripted_t1(env, seed, pinched, closed_at[-1])
    assert abs(_turned(env, yaw0)) > np.radians(20) and pinched.disturbed_at is None
    # too early, nothing turned yet: nothing to take back
    early = Disturbance.default("T1", after_release=False, at_s=0.5)()
    _scripted_t1(env, seed, early, 1.0)
    assert abs(_turned(env, yaw0)) < np.radians(1) and early.disturbed_at is None
    with pytest.raises(ValueError, match="no release to wait for"):
        Disturbance.default("T2", after_release=True)


def test_t2_disturbance_pushes_the_saucer_away_and_waits_for_its_subtask():
    env = TeaWorld(layout="ind")
    obs = env.reset(seed=3, tasks=("T1",))
    saucer0 = env.body_pose("saucer")
    make_disturbance(at_s=0.0, subtask="T2")(env, obs)  # T1 is running: nothing happens
    np.testing.assert_allclose(env.body_pose("saucer"), saucer0)

    obs = env.reset(seed=3, tasks=("T2",))  # staged: the cup is already in the hand
    assert obs.scene["held"] == "cup" and obs.gripper > 0.5
    hook = make_disturbance(at_s=0.5, subtask="T2")  # defaults: 12 cm away from the gripper
    X0, cup0 = env.body_pose("saucer"), env.body_pose("cup")
    away = X0[:2, 3] - obs.X_WE[:2, 3]
    for _ in range(4):  # 0.4 s into T2: too early
        obs, _ = env.step(obs.X_WE, 1.0)
        hook(env, obs)
    np.testing.assert_allclose(env.body_pose("saucer")[:3, 3], X0[:3, 3], atol=1e-3)
    obs, _ = env.step(obs.X_WE, 1.0)
    hook(env, obs)
    env.step(obs.X_WE, 1.0)
    moved = env.body_pose("saucer")[:2, 3] - X0[:2, 3]
    assert np.linalg.norm(moved) == pytest.approx(0.12, abs=0.005)
    assert moved @ away / (np.linalg.norm(moved) * np.linalg.norm(away)) > 0.99
    assert np.linalg.norm(env.body_pose("cup")[:3, 3] - cup0[:3, 3]) < 0.01  # the held cup stays in the hand
    with pytest.raises(ValueError, match="no disturbance for sub-task 'T5'"):
        make_disturbance(subtask="T5")


def test_base_motion_moves_the_base():
    env = TeaWorld(layout="ind", mobile_base=True)
    obs = env.reset(seed=3, tasks=("T1",))
    hook = BaseMotion()()
    X_WB0 = obs.X_WB.copy()
    for _ in range(10):
        hook(env, obs)
        obs, _ = env.step(obs.X_WE, 0.0)
    assert np.linalg.norm(obs.X_WB[:3, 3] - X_WB0[:3, 3]) > 0.005


def test_progress_drop_detector():
    rising = [(0.1 * k, "T1", 0.02 * k) for k in range(60)]
    assert not progress_dropped(rising, 3.0)
    dip = [(t, s, p - 0.3 if 3.0 <= t < 4.0 else p) for t, s, p in rising]
    assert progress_dropped(dip, 3.0)
    # progress rising steeply and set back by 0.2 -- to where it stood a second earlier -- is a drop
    steep = [(0.1 * k, "T1", 0.04 * k - (0.2 if k >= 30 else 0.0)) for k in range(50)]
    assert progress_dropped(steep, 3.0)
    later = [(t + 5.0, "T2", p) for t, _, p in dip]  # the same dip in a sub-task that began at 5 s
    assert progress_dropped(later, 3.0, "T2", start=5.0)
    assert not progress_dropped(later, 3.0, "T2", start=0.0)


def test_progress_change_pairs_a_disturbed_run_with_its_undisturbed_twin():
    plain = [(0.1 * k, "T1", 0.02 * k) for k in range(60)]
    lowered = [(t, s, p - 0.2 if t >= 3.0 else p) for t, s, p in plain]
    assert progress_change(lowered, plain, 3.0) == pytest.approx(-0.2)
    assert progress_change(plain, plain, 3.0) == pytest.approx(0.0)
    assert progress_change([(t, "T2", p) for t, _, p in plain], plain, 3.0) is None  # no T1 after the push


def test_disturbance_summary_pairs_twins_by_seed_and_counts_recoveries():
    from afford.bench.disturbance import summarise

    d = Disturbance.default("T2", at_s=1.0)
    rising = [(0.1 * k, "T2", 0.02 * k) for k in range(40)]
    dip = [(t, s, p - 0.3 if 1.0 <= t < 2.0 else p) for t, s, p in rising]

    def rec(outcomes, traces):
        return {"episodes": len(outcomes), "outcomes": outcomes, "progress": traces}

    def ep(seed, ok):
        return {"seed": seed, "outcomes": {"T2": "success" if ok else "timeout"}, "switch_times": {}}

    early = [(0.1 * k, "T2", 0.0) for k in range(5)]  # stopped before the push: not disturbed
    plain = rec([ep(1, True), ep(2, True), ep(3, True)], [rising, rising, early])
    dist = rec([{**ep(1, True), "disturbed_at": 1.0, "restarts": 1}, {**ep(2, False), "disturbed_at": 1.0},
                ep(3, False)], [dip, dip, early])
    s = summarise(plain, dist, d, ("T2",))
    assert (s.reached, s.dropped, s.recovered, s.twin_dropped) == (2, 2, 1, 0)
    assert (s.begun_again, s.twin_begun_again) == (1, 0)  # records from before restarts count none
    assert s.changes == pytest.approx([-0.15, -0.15]) and len(s.curves) == 2  # 0.3 for 1 s of the 2 s window
    assert [c.success for c in s.curves] == [True, False]
    # the undisturbed twin with the same dip counts as a drop of the ripple alone
    s = summarise(rec(plain["outcomes"], [dip, rising, early]), dist, d, ("T2",))
    assert s.twin_dropped == 1
    with pytest.raises(ValueError, match="different seeds"):
        summarise(rec([ep(9, True), ep(2, True), ep(3, True)], plain["progress"]), dist, d, ("T2",))
