"""The layouts as the paper's protocol needs them: a homed start that is the same
relative to the first object everywhere, a held-out set in parts of the workspace the
demonstrations never used, and robustness sets kept apart from it."""

import math

import numpy as np
import pytest

from afford.sim.catalog import LAYOUTS, PAPER_OOD, ROBUSTNESS
from afford.sim.layouts import (
    ARRANGEMENT,
    HOME_JOINTS,
    SPOON_HEADING,
    TURNED_HANDLE,
    demo_fraction,
    home_q,
    polar,
    relative_yaw,
    sample_layout,
    spread_yaw,
    turned_yaw,
)

N = 300


def _draw(layout, n=N, seed0=0):
    return [sample_layout(layout, np.random.default_rng(seed0 + i)) for i in range(n)]


def test_every_layout_is_paper_ood_or_robustness_or_ind():
    assert set(LAYOUTS) == {"ind", *PAPER_OOD, *ROBUSTNESS}
    assert not set(PAPER_OOD) & set(ROBUSTNESS)


@pytest.mark.parametrize("name", list(ARRANGEMENT))
def test_ood_regions_are_disjoint_from_the_demonstrations(name):
    """Per object, no held-out position lies in the box of (distance, bearing) that the
    demonstrations' positions span, with a margin: ood is new workspace, not new noise."""
    ind = np.array([polar(L, name) for L in _draw("ind")])
    ood = np.array([polar(L, name) for L in _draw("ood", seed0=10_000)])
    lo, hi = ind.min(axis=0), ind.max(axis=0)
    inside = np.all((ood >= lo - [0.005, math.radians(2)]) & (ood <= hi + [0.005, math.radians(2)]), axis=1)
    assert not inside.any(), f"{int(inside.sum())} ood {name} positions inside the demonstrations' region"
    # ... and the held-out set really is spread: both sides, nearer and farther
    b = ood[:, 1] - ind[:, 1].mean()
    r = ood[:, 0] - ind[:, 0].mean()
    assert (b > math.radians(15)).any() and (b < -math.radians(15)).any()
    assert (r < -0.05).any() and (r > 0.05).any()


def _about(y, centre):
    return (np.asarray(y) - centre + np.pi) % (2 * np.pi) - np.pi


def test_ood_keeps_yaws_relative_to_the_bearing_in_the_demonstrated_range():
    def spoon(L):  # the spoon's heading is drawn relative to the bowl's bearing
        return L.poses["spoon"][2] - math.atan2(L.poses["bowl"][1], L.poses["bowl"][0])

    for f, (lo, hi) in ((lambda L: relative_yaw(L, "bowl"), ARRANGEMENT["bowl"].yaw),
                        (spoon, SPOON_HEADING)):
        for layout in ("ind", "ood"):
            y = _about([f(L) for L in _draw(layout, seed0=10_000)], (lo + hi) / 2) + (lo + hi) / 2
            assert y.min() >= lo - 1e-9 and y.max() <= hi + 1e-9, layout
    # the cup and the teapot are turned by T1 and T3: any yaw, in every layout
    for name in ("cup", "teapot"):
        y = np.array([relative_yaw(L, name) for L in _draw("ind")])
        assert np.histogram(y, bins=8, range=(-np.pi, np.pi))[0].min() > N / 8 / 3


def test_yaw_extrapolation_set_is_outside_the_demonstrated_headings():
    ind = np.array([relative_yaw(L, "bowl") for L in _draw("ind")])
    ext = np.array([relative_yaw(L, "bowl") for L in _draw("yaw_extrap", seed0=20_000)])
    c = float(np.angle(np.exp(1j * ind).mean()))
    ind, ext = _about(ind, c), _about(ext, c)
    outside = (ext < ind.min() - math.radians(9)) | (ext > ind.max() + math.radians(9))
    assert outside.all()  # 10-35 degrees beyond one end
    assert (ext < ind.min()).any() and (ext > ind.max()).any()


def _tcp_seen_from(world, obj):
    """The gripper's start pose in a frame at the base turned to the object's bearing."""
    x, y, _ = world.layout_sample.poses[obj]
    b = math.atan2(y, x)
    X = world.site_pose("tcp")
    c, s = math.cos(-b), math.sin(-b)
    p = np.array([c * X[0, 3] - s * X[1, 3], s * X[0, 3] + c * X[1, 3], X[2, 3]])
    yaw = (math.atan2(X[1, 0], X[0, 0]) - b + np.pi) % (2 * np.pi) - np.pi
    return p, yaw


@pytest.mark.parametrize("task,obj", [("T1", "cup"), ("T3", "teapot"), ("T6", "spoon")])
def test_homed_start_is_the_same_relative_to_the_first_object(task, obj):
    from afford.sim import TeaWorld

    seen = []
    for layout in ("ind", "ood", "yaw_extrap"):
        w = TeaWorld(layout=layout)
        for seed in range(4):
            w.reset(seed=seed, tasks=(task,))
            L = w.layout_sample
            x, y, _ = L.poses[obj]
            tcp, yaw = _tcp_seen_from(w, obj)
            seen.append((tcp, yaw, math.hypot(x, y) - tcp[0]))  # ... and how far short of it
            recipe = HOME_JOINTS.copy()
            recipe[0] = math.atan2(y, x)
            np.testing.assert_allclose(w.data.qpos[:7] - L.q_spread, recipe, atol=1e-9)
            assert np.abs(L.q_spread).max() <= 0.04
    p = np.array([s[0] for s in seen])
    yaw = np.array([s[1] for s in seen])
    short = np.array([s[2] for s in seen])
    # short of the object, so the oriented frame's x-axis (handle -> tool) points back
    # toward the robot whatever the handle's yaw
    assert short.min() > 0.08
    # over the object's bearing (within what the 0.04 rad joint spread moves), facing it
    assert np.abs(np.arctan2(p[:, 1], p[:, 0])).max() < 0.15
    assert np.abs(yaw).max() < 0.2
    assert np.all(p[:, 2] > 0.3)  # well above the table, pointing down
    # the sector set hides its turn from the homing: its start is the unturned scene's
    w = TeaWorld(layout="sector")
    w.reset(seed=0, tasks=(task,))
    p_s, _ = _tcp_seen_from(w, obj)
    assert abs(math.atan2(p_s[1], p_s[0])) > math.radians(20)


def test_home_q_names_unknown_objects():
    L = sample_layout("ind", np.random.default_rng(0))
    with pytest.raises(ValueError, match="no object 'mug'"):
        home_q(L, "mug")


def test_turned_yaw_puts_the_handle_where_t1_and_t3_leave_it():
    L = sample_layout("ood", np.random.default_rng(3))
    for name in ("cup", "teapot"):
        x, y, _ = L.poses[name]
        handle = turned_yaw(L, name) + (0.0 if name == "cup" else np.pi)
        rel = (handle - math.atan2(y, x) - TURNED_HANDLE[name] + np.pi) % (2 * np.pi) - np.pi
        assert abs(rel) < 1e-9


def test_spread_yaw_leaves_no_wide_gap_in_any_first_n_demonstrations():
    """Demonstration k's yaw sits at ``demo_fraction(k)`` of the circle: any first n of
    them (a recording of 10, the first 5 of a sweep) leave no gap wider than 2 / n of
    it, where 10 independent draws leave about 3 / n on average."""
    L = sample_layout("ind", np.random.default_rng(0))
    for n in (3, 5, 10, 20, 33):
        arcs = []
        for k in range(n):
            S = spread_yaw(L, "teapot", demo_fraction(k))
            arcs.append((relative_yaw(S, "teapot") + np.pi) % (2 * np.pi) / (2 * np.pi))
            assert math.isclose(arcs[-1], demo_fraction(k), abs_tol=1e-9)
            assert {m: S.poses[m] for m in S.poses if m != "teapot"} == \
                   {m: L.poses[m] for m in L.poses if m != "teapot"}
            assert S.poses["teapot"][:2] == L.poses["teapot"][:2]
        a = np.sort(arcs)
        assert max(np.max(np.diff(a)), 1 + a[0] - a[-1]) <= 2 / n, (n, a)
    for bad, match in (((L, "bowl", 0.5), "cup's and the teapot's"), ((L, "teapot", 1.0), r"\[0, 1\)")):
        with pytest.raises(ValueError, match=match):
            spread_yaw(*bad)
    with pytest.raises(ValueError, match="non-negative int"):
        demo_fraction(-1)
