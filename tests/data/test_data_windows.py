"""Training windows: shapes, Diffusion-Policy padding, decoding back to the recorded
targets, task selection, noisy copies and subsampling."""

import numpy as np
import pytest

from afford.data import (
    load_training_windows,
    make_synthetic_episode,
    window_indices,
    write_episodes,
)
from afford.frames import ALL_REPRESENTATIONS, make_representation, progress_labels

L1, L2 = 40, 30


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    root = tmp_path_factory.mktemp("win")
    eps = [make_synthetic_episode(i, tasks=("T1", "T2"), steps_per_task=(L2, L1 + 1)) for i in range(3)]
    write_episodes(root, eps)
    return root, eps


def _segment(ep, task):
    (label, s, e), = ep.segments(task)
    return s, e


def test_window_indices_follow_diffusion_policy():
    idx = window_indices(20, 16, pad_before=1, pad_after=7)
    assert idx.shape == (20 - 16 + 7 + 1 + 1, 16)
    assert idx[0].tolist() == [0] + list(range(15))
    assert idx[-1].tolist() == list(range(11, 20)) + [19] * 7
    assert window_indices(7, 16, 1, 7).shape == (0, 16)


@pytest.mark.parametrize("rep_name", ALL_REPRESENTATIONS)
def test_shapes_and_decode_to_recorded_targets(root, rep_name):
    root, eps = root
    w = load_training_windows(root, representation=rep_name, task="T2", noise_copies=0)
    rep = make_representation(rep_name)
    lengths = [_segment(ep, "T2")[1] - _segment(ep, "T2")[0] for ep in eps]
    N = sum(L - 7 for L in lengths)  # starts -1 .. L-9
    assert w.obs.shape == (N, 2, rep.state_dim) and w.obs.dtype == np.float32
    assert w.actions.shape == (N, 16, 11) and w.actions.dtype == np.float32
    assert w.state_dim == rep.state_dim  # its layout: tests/frames/test_representations.py
    assert (w.representation, w.task, w.affordance, w.tool) == (rep_name, "T2", "cup_rim", "spout")
    assert len(w.data_hash) == 64
    dec = w.decode(slice(None))
    for j in range(N):
        ep = eps[w.episode_index[j]]
        s, e = _segment(ep, "T2")
        t = w.step_index[j] - s
        steps = np.clip(np.arange(t - 1, t + 15), 0, e - s - 1)
        np.testing.assert_allclose(dec.X_WE[j], ep.X_WE_target[s + steps], atol=2e-5)
        np.testing.assert_array_equal(dec.gripper[j], ep.gripper_cmd[s + steps])
        np.testing.assert_allclose(dec.progress[j], progress_labels(e - s)[steps], atol=1e-7)


@pytest.mark.parametrize("rep_name", ["oriented", "end_effector"])
def test_states_match_an_independent_encoding(root, rep_name):
    root, eps = root
    w = load_training_windows(root, representation=rep_name, task="T1", noise_copies=0)
    rep = make_representation(rep_name)
    ep = eps[1]
    s, e = _segment(ep, "T1")
    X_WT, X_WA = ep.tools["ee"][s:e], ep.affordances["mug_handle"][s:e]
    anchor = rep.anchor(X_WA[0], X_WT[0, :3, 3])
    j = np.flatnonzero((w.episode_index == 1) & (w.step_index == s + 10))[0]
    for k, t in enumerate((9, 10)):
        want = rep.encode_state(anchor, X_WT[t], ep.gripper[s + t], X_WA[t], ep.X_WE[s + t])
        np.testing.assert_allclose(w.obs[j, k], want, atol=1e-6)
    want_a = rep.encode_actions(anchor, ep.X_WE_target[s + 9:s + 25], ep.gripper_cmd[s + 9:s + 25],
                                progress_labels(e - s)[9:25], X_WA[10], ep.X_WE[s + 10])
    np.testing.assert_allclose(w.actions[j], want_a, atol=1e-6)


def test_padding_repeats_first_and_last_steps(root):
    root, eps = root
    w = load_training_windows(root, representation="oriented", task="T1", noise_copies=0)
    ep = eps[0]
    s, e = _segment(ep, "T1")
    L = e - s
    sel = np.flatnonzero(w.episode_index == 0)
    first, last = sel[0], sel[-1]
    assert w.step_index[first] == s and w.step_index[last] == s + L - 8
    np.testing.assert_array_equal(w.obs[first, 0], w.obs[first, 1])  # pad_before = 1
    np.testing.assert_array_equal(w.actions[first, 0], w.actions[first, 1])
    assert w.actions[first, 1, 10] == 0.0  # progress at the first step
    # pad_after = 7: the last window ends with 8 copies of the final step, progress 1.
    tail = w.actions[last, 8:]
    assert np.all(tail == tail[0]) and tail[0, 10] == 1.0
    assert not np.array_equal(w.actions[last, 7], w.actions[last, 8])
    # Executed actions[1:9] of the last window reach the final recorded step.
    np.testing.assert_allclose(w.decode(last).X_WE[8], ep.X_WE_target[e - 1], atol=2e-5)


def test_end_windows_observe_the_demonstrations_end_with_a_chunk_that_holds_at_progress_1(root):
    root, eps = root
    plain = load_training_windows(root, representation="oriented", task="T1", noise_copies=0)
    w = load_training_windows(root, representation="oriented", task="T1", noise_copies=0, end_windows=7)
    assert len(w) == len(plain) + 7 * len(eps)
    assert w.data_hash != plain.data_hash
    ep = eps[0]
    s, e = _segment(ep, "T1")
    last = np.flatnonzero(w.episode_index == 0)[-1]
    assert w.step_index[last] == e - 1  # the final step observed, as the policy sees it when done
    tail = w.actions[last, 1:]  # every executed action holds the final target, progress 1
    assert np.all(tail == tail[0]) and tail[0, 10] == 1.0
    np.testing.assert_allclose(w.decode(last).X_WE[1], ep.X_WE_target[e - 1], atol=2e-5)
    with pytest.raises(ValueError, match="end_windows .8. runs past the demonstration's last step: at most 7"):
        load_training_windows(root, task="T1", noise_copies=0, end_windows=8)


def test_task_selection_errors(root):
    root, _ = root
    with pytest.raises(ValueError, match="different affordance/tool.*cup_rim/spout"):
        load_training_windows(root, task=None, noise_copies=0)
    with pytest.raises(ValueError, match=r"task 'T7' has no segments; labels in the dataset: \['T1', 'T2'\]"):
        load_training_windows(root, task="T7", noise_copies=0)
    with pytest.raises(ValueError, match="unknown representation 'polar'"):
        load_training_windows(root, representation="polar", task="T1", noise_copies=0)
    with pytest.raises(ValueError, match="subsample must be an integer >= 1"):
        load_training_windows(root, task="T1", subsample=0, noise_copies=0)


def test_task_none_on_single_subtask_dataset(tmp_path):
    write_episodes(tmp_path, [make_synthetic_episode(i, steps_per_task=20) for i in range(2)])
    w = load_training_windows(tmp_path, noise_copies=0)
    assert w.task is None and w.tasks == ["T1"] and len(w) == 2 * (20 - 7)


def test_noisy_copies(root):
    root, eps = root
    clean = load_training_windows(root, task="T2", noise_copies=0)
    w = load_training_windows(root, task="T2", noise_copies=5, noise_sigma=0.01, seed=1)
    assert len(w) == 6 * len(clean)
    assert len(load_training_windows(root, task="T2", seed=1)) == len(w)  # 5 copies: the recipe's default
    c0 = w.copy_index == 0
    np.testing.assert_array_equal(w.obs[c0], clean.obs)
    np.testing.assert_array_equal(w.actions[c0], clean.actions)
    diff = w.obs[w.copy_index == 1] - clean.obs
    assert 0.003 < np.std(diff[..., :3]) < 0.05  # position noise on the order of sigma
    # Noisy observations, but the decoded targets are still the recorded ones.
    dec = w.decode(np.flatnonzero(w.copy_index == 3))
    np.testing.assert_allclose(dec.X_WE, clean.decode(slice(None)).X_WE, atol=2e-5)
    again = load_training_windows(root, task="T2", noise_copies=5, noise_sigma=0.01, seed=1)
    np.testing.assert_array_equal(again.obs, w.obs)
    # The copies are part of what the policy learns from: another recipe, another hash (issue 16).
    assert w.data_hash != clean.data_hash
    assert load_training_windows(root, task="T2", noise_copies=5, noise_sigma=0.02, seed=1).data_hash != w.data_hash
    assert load_training_windows(root, task="T2", noise_copies=5, noise_sigma=0.01, seed=2).data_hash != w.data_hash


def test_subsampling_keeps_every_phase(root):
    root, eps = root
    w = load_training_windows(root, task="T1", subsample=2, noise_copies=0)
    assert w.fps == 5.0 and w.subsample == 2
    lengths = [len(range(_segment(ep, "T1")[0] + p, _segment(ep, "T1")[1], 2)) for ep in eps for p in (0, 1)]
    assert len(w) == sum(L - 7 for L in lengths)
    dec = w.decode(0)
    ep = eps[0]
    s, _ = _segment(ep, "T1")
    np.testing.assert_allclose(dec.X_WE[2], ep.X_WE_target[s + 2], atol=2e-5)
    np.testing.assert_allclose(dec.X_WE[3], ep.X_WE_target[s + 4], atol=2e-5)


def test_data_hash_tracks_content(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    write_episodes(a, [make_synthetic_episode(0, steps_per_task=20)])
    ep = make_synthetic_episode(0, steps_per_task=20)
    ep.gripper_cmd[3] = 0.5
    write_episodes(b, [ep])
    ha = load_training_windows(a, "oriented", noise_copies=0).data_hash
    assert ha == load_training_windows(a, "global", noise_copies=0).data_hash
    assert ha != load_training_windows(b, "oriented", noise_copies=0).data_hash


def test_episode_selection_and_normalizers(root):
    root, eps = root
    full = load_training_windows(root, task="T1", noise_copies=0)
    two = load_training_windows(root, task="T1", episodes=2, noise_copies=0)
    assert set(two.episode_index) == {0, 1}
    np.testing.assert_array_equal(two.obs, full.obs[full.episode_index < 2])
    only = load_training_windows(root, task="T1", episodes=[2], noise_copies=0)
    assert set(only.episode_index) == {2} and only.data_hash != full.data_hash
    with pytest.raises(ValueError, match=r"episodes \[7\] are not among"):
        load_training_windows(root, task="T1", episodes=[7], noise_copies=0)
    obs_n, act_n = full.normalizers()
    y = act_n.normalize(full.actions.astype(np.float64))
    assert y.min() >= -1 - 1e-9 and y.max() <= 1 + 1e-9
    assert obs_n.dim == full.state_dim and act_n.dim == 11


def test_a_subtask_naming_an_unrecorded_tool_is_a_clear_error():
    """Metadata edited after recording (the writer refuses such an episode): a ValueError
    naming the frame, not a KeyError from deep inside."""
    import pytest

    from afford.data import load_training_windows
    from afford.data.synthetic import make_synthetic_episode

    ep = make_synthetic_episode(0, tasks=("T1",), steps_per_task=(30, 40))
    ep.subtasks["T1"] = {**ep.subtasks["T1"], "tool": "laser"}
    with pytest.raises(ValueError, match="names tool 'laser', which the episode does not record"):
        load_training_windows([ep], task="T1")


def test_a_target_the_hand_carries_is_seen_where_it_was_grasped(tmp_path):
    """The last 15 steps of T1 carry the handle up with the closed hand: every copy of the
    windows sees it where the hand closed on it (afford.frames.held), so the lift shows."""
    from afford.frames import held_sources, seen_affordances

    ep = make_synthetic_episode(0, tasks=("T1",), steps_per_task=40)
    X_WA, X_WE = ep.affordances["mug_handle"], ep.X_WE
    ep.gripper[:] = 0.0
    ep.gripper[25:] = 1.0
    X_EA = np.linalg.inv(X_WE[25]) @ X_WA[25]
    for t in range(25, 40):
        X_WE[t] = X_WE[25].copy()
        X_WE[t, 2, 3] += 0.01 * (t - 25)  # straight up, 1 cm a step
        X_WA[t] = X_WE[t] @ X_EA
    ep.tools["ee"][:] = X_WE
    write_episodes(tmp_path, [ep])
    rep = make_representation("oriented")
    w = load_training_windows(tmp_path, task="T1", noise_copies=2, seed=0)
    assert (held_sources(X_WA, X_WE, ep.gripper)[25:] == 25).all()
    anchor = rep.anchor(X_WA[0], X_WE[0, :3, 3])
    want = rep.encode_state(anchor, X_WE, ep.gripper, seen_affordances(X_WA, X_WE, ep.gripper), X_WE)
    clean = w.copy_index == 0
    for j in np.flatnonzero(clean):
        np.testing.assert_allclose(w.obs[j, 1], want[w.step_index[j]], atol=1e-6)
    last = np.flatnonzero(clean)[-1]
    assert w.obs[last, 1, 2] - want[25, 2] == pytest.approx(0.01 * (w.step_index[last] - 25), abs=1e-6)
    # a noisy copy's carried steps take their position from one (noisy) grasp step, so
    # they climb 1 cm a step as well, up to the noise
    noisy = [j for j in np.flatnonzero(w.copy_index == 1) if w.step_index[j] >= 26]
    slope = np.polyfit(w.step_index[noisy], w.obs[noisy, 1, 2], 1)[0]
    assert slope == pytest.approx(0.01, abs=0.003)


def test_windows_record_the_demonstrations_grasp_of_a_held_tool(root):
    root, eps = root
    spout = load_training_windows(root, task="T2", noise_copies=0)
    (label, s, e), = eps[0].segments("T2")
    X_ES = np.linalg.inv(eps[0].X_WE[s]) @ eps[0].tools["spout"][s]  # rigid in the hand
    np.testing.assert_allclose(spout.tool_grasp, X_ES, atol=1e-9)
    assert load_training_windows(root, task="T1", noise_copies=0).tool_grasp is None  # the hand itself


def test_the_demonstrations_grasp_leaves_out_steps_after_the_tool_is_let_go(tmp_path):
    ep = make_synthetic_episode(0, tasks=("T2",), steps_per_task=40)
    (label, s, e), = ep.segments("T2")
    X_ES = np.linalg.inv(ep.X_WE[s]) @ ep.tools["spout"][s]
    ep.gripper[s:e] = 1.0
    ep.gripper[e - 10:e] = 0.0  # let go: the tool stays put while the hand backs off 1 cm a step
    for t in range(e - 10, e):
        ep.tools["spout"][t] = ep.tools["spout"][e - 11]
        ep.X_WE[t] = ep.X_WE[e - 11].copy()
        ep.X_WE[t, 2, 3] += 0.01 * (t - e + 11)
    write_episodes(tmp_path, [ep])
    w = load_training_windows(tmp_path, task="T2", noise_copies=0)
    np.testing.assert_allclose(w.tool_grasp, X_ES, atol=1e-9)
    # the let-go tool is seen carried by its last grasp: the back-off shows in the state
    # (1 cm a step, up to the synthetic cup's own drift of about 1 mm a step)
    after = w.step_index >= e - 10
    slope = np.polyfit(w.step_index[after], w.obs[after, 1, 2], 1)[0]
    assert slope == pytest.approx(0.01, abs=0.002)
    ep.gripper[s:e] = 0.0  # never closed on it: no grasp to retarget by
    write_episodes(tmp_path / "open", [ep])
    assert load_training_windows(tmp_path / "open", task="T2", noise_copies=0).tool_grasp is None


def test_progress_input_shows_each_observed_step_with_its_progress(root):
    _, eps = root
    plain = load_training_windows(eps, task="T1", noise_copies=1)
    w = load_training_windows(eps, task="T1", noise_copies=1, progress_input=True)
    state = plain.state_dim  # the progress comes after the state
    assert w.state_dim == state + 1 and w.obs.shape[2] == state + 1
    np.testing.assert_array_equal(w.obs[..., :state], plain.obs)  # the state is as it was
    np.testing.assert_array_equal(w.actions, plain.actions)
    clean = w.copy_index == 0
    s, e = _segment(eps[0], "T1")
    labels = progress_labels(e - s)
    first = clean & (w.episode_index == eps[0].index)
    t = w.step_index[first] - s  # the latest observed step of each window
    # the observed progress is that step's own label (the window before it, the step before)
    np.testing.assert_allclose(w.obs[first, -1, state], labels[t], atol=1e-6)
    np.testing.assert_allclose(w.obs[first, 0, state], labels[np.maximum(t - 1, 0)], atol=1e-6)
    noisy = w.obs[~clean][..., state]
    assert 0.0 <= noisy.min() and noisy.max() <= 1.0 and np.abs(noisy - w.obs[clean][..., state]).max() > 0.01
    assert w.normalizers()[0].kinds[-1] == "unit" and w.data_hash != plain.data_hash


def test_windows_record_the_affordances_mean_bearing_from_the_tool_at_the_starts(root):
    from afford.frames import bearing, mean_bearing

    root, eps = root
    w = load_training_windows(root, task="T2", noise_copies=2, seed=0)
    starts = []
    for ep in eps:
        (label, s, e), = ep.segments("T2")
        spec = ep.subtasks[label]
        starts.append(bearing(ep.affordances[spec["affordance"]][s], ep.tools[spec["tool"]][s, :3, 3]))
    assert w.affordance_bearing == pytest.approx(mean_bearing(starts), abs=1e-12)  # the clean starts
    assert np.ptp(starts) > 0  # the episodes differ, so it is their mean, not one of them


def _with_commands(ep, changes: dict[int, float]):
    """``ep`` with its gripper command set to each value from each step on."""
    import dataclasses

    cmd = np.zeros(ep.length)
    for step, value in sorted(changes.items()):
        cmd[step:] = value
    return dataclasses.replace(ep, gripper_cmd=cmd)


def test_quickest_reversal_binarises_commands_as_the_runner_does():
    from afford.data.windows import quickest_reversal

    # closed from step 2 (0.5 counts as closed), open from step 4, closed again from step 9
    assert quickest_reversal([0.0, 0.49, 0.5, 1.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.9], 10.0) == pytest.approx(
        {"open": 0.2, "close": 0.5})
    assert quickest_reversal([0.0, 0.0, 1.0, 1.0], 10.0) == {}  # one change reverses nothing


def test_windows_record_the_quickest_gripper_reversal_per_way_over_the_segments():
    base = [make_synthetic_episode(i, tasks=("T1",), steps_per_task=40) for i in range(2)]
    eps = [_with_commands(base[0], {10: 1.0, 16: 0.0, 30: 1.0}),  # open after 0.6 s, close after 1.4 s
           _with_commands(base[1], {5: 1.0, 25: 0.0, 29: 1.0})]  # open after 2.0 s, close after 0.4 s
    w = load_training_windows(eps, task="T1", noise_copies=0)
    assert w.quickest_reversal == pytest.approx({"open": 0.6, "close": 0.4})
    plain = load_training_windows(base, task="T1", noise_copies=0)
    assert plain.quickest_reversal == {}  # the synthetic demonstrations close once
    assert plain.data_hash != w.data_hash  # the commands are part of what the windows are cut from


def _with_frames(ep):
    """``ep`` with a front camera whose frame at step t shows t in its first pixel."""
    frames = np.zeros((ep.length, 4, 6, 3), np.uint8)
    frames[:, 0, 0, 0] = np.arange(ep.length) % 256
    ep.images = {"front": frames}
    return ep


def test_windows_carry_the_frames_of_their_observed_steps(root):
    _, eps = root
    eps = [_with_frames(make_synthetic_episode(i, tasks=("T1", "T2"), steps_per_task=(L2, L1 + 1))) for i in range(2)]
    w = load_training_windows(eps, representation="image", task="T2", cameras=("front",), noise_copies=1)
    assert w.frame_index.shape == (len(w), 2)
    shown = w.frames["front"][w.frame_index][..., 0, 0, 0]  # (N, 2): the step each observed frame shows
    # the frames of steps t-1 and t (one repeated where the sampler pads), clean and noisy copies alike
    np.testing.assert_array_equal(shown[:, 1], w.step_index)
    assert set(np.unique(shown[:, 1] - shown[:, 0])) == {0, 1} and shown.min() == L2
    used = sum(e - s for ep in eps for (_, s, e) in ep.segments("T2"))
    assert len(w.frames["front"]) == used  # each used step once, shared by the copies
    plain = load_training_windows(eps, representation="image", task="T2", noise_copies=1)
    assert plain.frame_index is None and not plain.frames and plain.data_hash != w.data_hash


def test_windows_refuse_a_camera_the_recording_lacks(root):
    path, _ = root
    with pytest.raises(ValueError, match=r"no images of camera\(s\) \['front'\] \(recorded: none\); record with images"):
        load_training_windows(path, representation="image", task="T2", cameras=("front",))


def test_an_episode_that_labels_its_own_progress_trains_on_those_labels(tmp_path):
    # a redo demonstration: progress rises, drops where the work was undone, rises to 1
    knots = [[0, 0.0], [19, 0.6], [20, 0.1], [39, 1.0]]
    plain = make_synthetic_episode(0, steps_per_task=40)
    redo = make_synthetic_episode(0, steps_per_task=40)
    redo.extra["progress_knots"] = {"T1": knots}
    write_episodes(tmp_path / "plain", [plain])
    write_episodes(tmp_path / "redo", [redo])  # the labels travel with the stored episode
    w = load_training_windows(tmp_path / "redo", task="T1", noise_copies=0)
    wp = load_training_windows(tmp_path / "plain", task="T1", noise_copies=0)
    (_, s, e), = redo.segments("T1")
    t = w.step_index - s  # the latest observed step: action row 1 is its own
    expected = np.interp(t, *np.asarray(knots, dtype=float).T)
    np.testing.assert_allclose(w.actions[:, 1, -1], expected, atol=1e-6)
    assert w.actions[t == 20, 1, -1] < w.actions[t == 19, 1, -1] - 0.4
    np.testing.assert_allclose(wp.actions[:, 1, -1], progress_labels(e - s)[wp.step_index - s], atol=1e-6)
    np.testing.assert_array_equal(w.obs, wp.obs)  # only the labels differ, and the hash says so
    assert w.data_hash != wp.data_hash


def test_malformed_progress_knots_are_refused_naming_the_segment():
    ep = make_synthetic_episode(0, steps_per_task=20)
    for bad in ([[0, 0.0]], [[0, 0.0], [5, 1.5]], [[3, 0.0], [3, 1.0]]):
        ep.extra["progress_knots"] = {"T1": bad}
        with pytest.raises(ValueError, match="progress_knots of 'T1'"):
            ep.progress("T1", np.arange(20))
