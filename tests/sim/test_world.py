"""Controller tracking, events, reproducibility, observations, cameras and markers."""

import pickle

import numpy as np
import pytest

from afford.sim import SUBTASKS, TeaWorld, make_demonstrator
from afford.sim.catalog import CONTROL_DT


@pytest.fixture(scope="module")
def world():
    return TeaWorld(layout="ind")


def _hold(world, X, g=0.0, n=10):
    info = None
    for _ in range(n):
        obs, info = world.step(X, g)
    return obs, info


def test_controller_tracks_a_moved_target(world):
    obs = world.reset(seed=0)
    X = obs.X_WE.copy()
    X[:3, 3] += [0.05, -0.04, -0.06]
    obs, _ = _hold(world, X, n=15)
    assert np.linalg.norm(obs.X_WE[:3, 3] - X[:3, 3]) < 0.003
    np.testing.assert_allclose(obs.X_WE[:3, :3], X[:3, :3], atol=0.02)
    assert obs.t == pytest.approx(15 * CONTROL_DT)


def test_observation_fields(world):
    obs = world.reset(seed=0)
    assert obs.X_WE.shape == (4, 4) and obs.q.shape == (7,)
    assert 0.0 <= obs.gripper < 0.05  # starts open
    for name in ("cup_handle", "cup_center", "saucer_center", "teapot_handle", "bowl_center",
                 "spoon_handle", "teapot_place"):
        assert obs.affordances[name].shape == (4, 4)
    np.testing.assert_array_equal(obs.tools["ee"], obs.X_WE)
    assert set(obs.tools) == {"ee", "teapot_spout", "spoon_scoop"}
    obs, _ = _hold(world, obs.X_WE, g=1.0, n=8)
    assert obs.gripper > 0.95  # closes fully on nothing


def test_unreachable_target_is_a_joint_limit_violation(world):
    obs = world.reset(seed=0)
    X = obs.X_WE.copy()
    X[:3, 3] = [1.4, 0.0, 0.3]  # beyond the arm's reach: the elbow straightens to its limit
    for _ in range(40):
        obs, info = world.step(X, 0.0)
    assert world.outcome("T1") == "joint_limit"


def test_pushing_into_the_table_is_a_table_collision(world):
    obs = world.reset(seed=0)
    X0, X = obs.X_WE.copy(), obs.X_WE.copy()
    X[:3, 3] = [0.42, -0.16, -0.03]  # below the table top, clear of the objects
    seen = False
    for k in range(40):
        Xk = X0.copy()
        Xk[:3, 3] += min(1.0, (k + 1) / 20) * (X[:3, 3] - X0[:3, 3])
        obs, info = world.step(Xk, 0.0)
        seen |= info["events"]["table_collision"]
    assert seen and world.outcome("T1") == "table_collision"


def test_same_seed_reproduces_the_episode():
    def run(seed):
        w = TeaWorld(layout="ood")
        obs = w.reset(seed=seed, tasks=("T1",))
        demo = make_demonstrator("T1", rng=np.random.default_rng(seed))
        traj = []
        for _ in range(40):
            X, g = demo.act(obs)
            obs, _ = w.step(X, g)
            traj.append(obs.X_WE.copy())
        return np.array(traj), obs.affordances["cup_handle"]

    a, ha = run(5)
    b, hb = run(5)
    c, hc = run(6)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ha, hb)
    assert np.abs(a - c).max() > 1e-3 and np.abs(ha - hc).max() > 1e-3


def test_layouts_are_seeded_and_differ():
    ind, ood = TeaWorld(layout="ind"), TeaWorld(layout="ood")
    p_ind = [ind.reset(seed=s).affordances["cup_handle"][:3, 3] for s in range(5)]
    p_ood = [ood.reset(seed=s).affordances["cup_handle"][:3, 3] for s in range(5)]
    assert len({tuple(np.round(p, 6)) for p in p_ind}) == 5
    # (tests/sim/test_layouts.py checks that the ood regions are disjoint from the ind ones)
    assert np.abs(np.array(p_ind) - np.array(p_ood)).max() > 0.02


def test_the_world_places_the_ood_cup_where_the_layout_says():
    """(tests/sim/test_layouts.py checks that the ood regions are disjoint from the ind ones.)"""
    from afford.sim.layouts import sample_layout

    # and the world puts the cup where the layout says
    env = TeaWorld(layout="ood")
    env.reset(seed=3)
    np.testing.assert_allclose(env.body_pose("cup")[:2, 3],
                               sample_layout("ood", np.random.default_rng(3)).poses["cup"][:2], atol=0.01)


def test_sector_layout_is_the_ind_scene_turned_about_the_base():
    """Same seed: every object turned by one angle of 25-35 degrees (either way) about the
    robot base, so distances and relative yaws between objects are kept; the homed start
    does not see the turn."""
    from afford.sim.layouts import sample_layout

    turns = []
    for seed in range(6):
        ind = sample_layout("ind", np.random.default_rng(seed))
        sector = sample_layout("sector", np.random.default_rng(seed))
        turn = {n: np.angle(complex(*sector.poses[n][:2]) / complex(*ind.poses[n][:2])) for n in ind.poses}
        assert np.ptp(list(turn.values())) < 1e-9, turn  # one rigid turn
        for n, (x, y, yaw) in ind.poses.items():
            assert np.hypot(x, y) == pytest.approx(np.hypot(*sector.poses[n][:2]))
            assert sector.poses[n][2] - yaw == pytest.approx(turn["cup"])
        np.testing.assert_array_equal(sector.q_spread, ind.q_spread)
        assert sector.home_turn == pytest.approx(turn["cup"])
        turns.append(np.degrees(turn["cup"]))
    assert all(25 <= abs(t) <= 35 for t in turns), turns
    assert min(turns) < 0 < max(turns)
    # the world places the objects where the layout says
    env = TeaWorld(layout="sector")
    env.reset(seed=0)
    cup = sample_layout("sector", np.random.default_rng(0)).poses["cup"]
    assert np.hypot(*(env.body_pose("cup")[:2, 3] - cup[:2])) < 0.01


def test_mobile_base_moves_the_arm_and_keeps_tracking():
    w = TeaWorld(mobile_base=True)
    obs = w.reset(seed=0)
    X = obs.X_WE.copy()
    w.move_base(0.05, 0.03, 0.1)
    obs, _ = _hold(w, X, n=15)
    np.testing.assert_allclose(obs.X_WB[:2, 3], [0.05, 0.03], atol=1e-4)
    assert np.linalg.norm(obs.X_WE[:3, 3] - X[:3, 3]) < 0.005  # world target held
    w.set_base_velocity(0.1, 0.0, 0.0)
    obs, _ = _hold(w, X, n=5)
    assert obs.X_WB[0, 3] > 0.09


def test_a_driving_base_does_not_drag_a_held_world_target():
    """The controller damps the TCP's world velocity, the base's motion included: damping
    the joints' velocity alone held a world-fixed target 4.7 mm behind a base driving at
    0.04 m/s and turning at 0.08 rad/s."""
    w = TeaWorld(mobile_base=True)
    X = w.reset(seed=0).X_WE.copy()
    w.set_base_velocity(0.04, 0.02, 0.08)
    obs, _ = _hold(w, X, n=10)
    assert obs.X_WB[0, 3] > 0.03  # the base drove
    assert np.linalg.norm(obs.X_WE[:3, 3] - X[:3, 3]) < 0.001
    w.set_base_velocity(0.0, 0.0, 0.0)  # standing again: nothing of the drive is left over
    obs, _ = _hold(w, X, n=3)
    assert np.linalg.norm(obs.X_WE[:3, 3] - X[:3, 3]) < 0.001
    np.testing.assert_allclose(w.data.qvel[w.base_v], 0.0, atol=1e-6)
    base = obs.X_WB.copy()
    obs, _ = _hold(w, X, n=10)  # the arm's reactions do not push the base
    np.testing.assert_array_equal(obs.X_WB, base)


def test_contacts_see_a_world_still_hand_still_on_a_driving_base():
    """Friction acts on the velocity the contact solver sees. With the base a teleported
    mocap body that was the arm's joints compensating the drive, 4-6 cm/s at the hand, and a
    pinch held still in the world turned the cup it closed on by 15-36 deg."""
    import mujoco

    w = TeaWorld(mobile_base=True)
    X = w.reset(seed=0).X_WE.copy()
    w.set_base_velocity(0.04, 0.02, 0.08)
    _hold(w, X, n=10)
    vel = np.zeros(6)  # (angular, linear) in the world
    mujoco.mj_objectVelocity(w.model, w.data, mujoco.mjtObj.mjOBJ_BODY, w.body["hand"], vel, 0)
    arm_only = np.zeros((3, w.model.nv))
    mujoco.mj_jacBody(w.model, w.data, arm_only, None, w.body["hand"])
    assert np.linalg.norm(arm_only[:, w.arm_v] @ w.data.qvel[w.arm_v]) > 0.02  # the arm compensates
    assert np.linalg.norm(vel[3:]) < 0.005 and np.linalg.norm(vel[:3]) < 0.01


def test_every_subtask_names_frames_the_world_observes():
    """The sub-task table is what specs and policies are built from: its affordance and tool
    names must be frames the world reports, its thresholds and time limits usable."""
    obs = TeaWorld(layout="ind").reset(seed=0)
    assert list(SUBTASKS) == [f"T{i}" for i in range(1, 8)]
    for name, s in SUBTASKS.items():
        assert s.affordance in obs.affordances and s.tool in obs.tools, name
        assert 0 < s.threshold < 1 and s.max_steps > 0, name
        np.testing.assert_allclose(obs.affordances[s.affordance][3], [0, 0, 0, 1])  # a pose, not a point


def test_cameras_and_aruco_markers_are_detectable():
    cv2 = pytest.importorskip("cv2")
    w = TeaWorld(image_size=(480, 640))
    w.reset(seed=0)
    img = w.render("front", depth=True)
    rgb, depth = img["front"], img["front_depth"]
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
    assert depth.shape == (480, 640) and 0.3 < np.median(depth) < 2.0
    layout = w.marker_layout()
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50),
                                  cv2.aruco.DetectorParameters())
    corners, ids, _ = det.detectMarkers(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ids is not None
    cam = layout["cameras"]["front"]
    X_CW = np.linalg.inv(cam["X_WC"])
    found = 0
    by_id = {m["id"]: (o, m) for o, v in layout["objects"].items() for m in v["markers"]}
    assert len(by_id) == sum(len(v["markers"]) for v in layout["objects"].values())  # ids unique
    for c, i in zip(corners, ids.ravel(), strict=True):
        name, marker = by_id[int(i)]
        entry = layout["objects"][name]
        s = marker["side_m"]
        X_WM = w.body_pose(name) @ marker["X_OM"]
        # the documented marker frame projects onto the detected corners
        pts = [X_WM @ np.array([x, y, 0, 1.0]) for x, y in
               ((-s / 2, s / 2), (s / 2, s / 2), (s / 2, -s / 2), (-s / 2, -s / 2))]
        uv = []
        for p in pts:
            q = cam["K"] @ (X_CW @ p)[:3]
            uv.append(q[:2] / q[2])
        assert np.abs(np.array(uv) - c.reshape(4, 2)).max() < 3.0
        # and the affordance poses in the object frame land on the affordance frames
        for a, X_OA in entry["X_OA"].items():
            np.testing.assert_allclose(w.body_pose(name) @ X_OA, w.site_pose(a), atol=1e-9)
        found += 1
    assert found >= 2
    wrist = w.render("wrist")["wrist"]
    assert wrist.std() > 5  # the wrist camera sees the scene, not the sky


def test_the_episode_reads_the_physics_but_does_not_shadow_or_reach_into_it(world):
    world.reset(seed=0)
    assert world.held is world.physics.held and world.tick == world.physics.tick == 0
    with pytest.raises(AttributeError, match="'held' is the physics' state"):
        world.held = "cup"
    with pytest.raises(AttributeError):
        world._drops_vol  # noqa: B018 (private to the physics)
    events = world.physics.step(world.observe().X_WE, 0.0)  # the physics: flags, no outcome
    assert set(events) == {"joint_limit_violation", "dropped", "knocked_over", "table_collision"}
    assert not hasattr(world.physics, "outcome")


def test_a_failed_warm_up_draws_the_next_layout_and_gives_up_with_a_clear_error(monkeypatch):
    """Staging T2 runs T1's demonstrator first; when that warm-up fails (a start it cannot
    work from), reset draws the seed's next layout instead of crashing, and names the
    layout and seed once every draw failed."""
    import afford.sim.episode as episode

    real, calls = episode.run_subtask, []

    def fail_first(*args, **kwargs):
        calls.append(args[1])
        if len(calls) == 1:
            return type("Run", (), {"success": False})()
        return real(*args, **kwargs)

    world = TeaWorld(layout="ind")
    first = episode.sample_layout("ind", np.random.default_rng(3), False)
    first_q0 = episode.home_q(first, SUBTASKS["T2"].home_object)
    monkeypatch.setattr(episode, "run_subtask", fail_first)
    obs = world.reset(seed=3, tasks=("T2",))
    assert calls == ["T1", "T1"]
    assert not np.allclose(world.q0, first_q0)  # another layout, drawn from the same seed
    assert obs.gripper > 0.5  # the second warm-up grasped the cup

    monkeypatch.setattr(episode, "run_subtask", lambda *a, **k: type("Run", (), {"success": False})())
    with pytest.raises(episode.StagingError, match=r"T2 on layout 'ind' \(seed 3\) in 4 draws") as caught:
        world.reset(seed=3, tasks=("T2",))
    error = pickle.loads(pickle.dumps(caught.value))  # as a worker process hands it back
    assert (error.task, error.layout, error.seed, error.attempts) == ("T2", "ind", 3, 4)
    assert str(error) == str(caught.value) and isinstance(error, RuntimeError)


def test_homing_brings_the_arm_to_the_start_its_demonstrations_had():
    """A sub-task demonstrated from the homed arm (T3) can be started mid-composite by
    homing first: the path ends at ``home_q`` without any failure event, no joint moves
    much faster than the homing speed, and a homed arm has nowhere to go. T3's turn is
    then judged from the homed hand, where its policy's frame is anchored, not from where
    the hand was as the runner began the sub-task."""
    from afford.robots import SimRobot
    from afford.sim.episode import HOMING_SPEED
    from afford.sim.subtasks import homed_start

    assert [t for t in SUBTASKS if homed_start(t)] == ["T1", "T3", "T6"]
    world = TeaWorld(layout="ind")
    obs = world.reset(seed=4, tasks=("T3",))
    assert world.homing_path("T3") == []  # reset homed it
    X = obs.X_WE.copy()
    X[:3, 3] += [0.03, 0.12, -0.12]  # over toward the saucer, lower, as T2 leaves it
    for s in np.linspace(0.1, 1.0, 20):
        target = obs.X_WE.copy()
        target[:3, 3] += s * (X[:3, 3] - obs.X_WE[:3, 3])
        world.step(target, 0.0)
    moved = world.physics.data.qpos[:7].copy()
    assert np.abs(moved - world.home_q("T3")).max() > np.radians(10)
    world.begin_subtask("T3")  # as the runner does, before it homes the arm
    toward_before = world.physics.turn_toward["teapot"]
    speeds = []
    robot = SimRobot(world, world.observe(), on_tick=lambda env, o: speeds.append(np.abs(env.physics.data.qvel[:7]).max()))
    robot.home("T3")
    from afford.frames import rotation_angle
    from afford.panda import dh_forward_kinematics

    X_home = obs.X_WB @ dh_forward_kinematics(world.home_q("T3"))
    now = world.observe()
    assert np.linalg.norm(now.X_WE[:3, 3] - X_home[:3, 3]) < 0.003
    assert rotation_angle(now.X_WE[:3, :3], X_home[:3, :3]) < np.radians(1.0)
    # the redundant joints settle slowly under the controller's weak null-space pull
    assert np.abs(now.q - world.home_q("T3")).max() < np.radians(4.0), np.degrees(now.q - world.home_q("T3"))
    assert max(speeds) < 1.3 * HOMING_SPEED
    assert not any(robot.events.values()), robot.events
    h, e = now.affordances["teapot_handle"][:2, 3], now.X_WE[:2, 3]
    toward = np.arctan2(e[1] - h[1], e[0] - h[0])
    assert world.physics.turn_toward["teapot"] == pytest.approx(toward)
    assert abs((toward - toward_before + np.pi) % (2 * np.pi) - np.pi) > np.radians(5)


def test_a_demonstration_reset_spreads_only_the_turned_object_of_the_first_sub_task():
    """``reset(demo=k)`` sets T3's teapot yaw at ``demo_fraction(k)`` of the circle; a
    sub-task without a ``spread_yaw`` (T1) starts exactly as without it."""
    import math

    from afford.sim.layouts import demo_fraction

    env = TeaWorld(layout="ind")
    for k in (0, 4, 9):
        obs = env.reset(seed=7, tasks=("T3",), demo=k)
        c, h = obs.affordances["teapot_base"][:3, 3], obs.affordances["teapot_handle"][:3, 3]
        body = math.atan2(h[1] - c[1], h[0] - c[0]) + np.pi  # the handle is along the teapot's -x
        at = (body - math.atan2(c[1], c[0]) + np.pi) % (2 * np.pi) / (2 * np.pi)
        gap = (at - demo_fraction(k) + 0.5) % 1.0 - 0.5
        assert abs(gap) < 0.01, (k, at, demo_fraction(k))
    plain = env.reset(seed=7, tasks=("T1",))
    asked = env.reset(seed=7, tasks=("T1",), demo=3)
    np.testing.assert_array_equal(plain.q, asked.q)
    for name in plain.affordances:
        np.testing.assert_array_equal(plain.affordances[name], asked.affordances[name])
