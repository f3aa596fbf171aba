"""The tea set's ArUco markers: visual only, clear of each other and of the handles on
every variant, and seen at the yaws where the single marker of the earlier cup faced away."""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
import pytest

from afford.frames import rotation_angle
from afford.sim import TeaWorld
from afford.sim.markers import MARKERS, marker_geom_name, marker_ids
from afford.sim.objects import CUP_VARIANTS, TEAPOT_VARIANTS
from afford.sim.scene import build_scene


def _model(cup, teapot, markers=True):
    xml, assets = build_scene(cup, teapot, markers=markers)
    m = mujoco.MjModel.from_xml_string(xml, assets)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


def _geoms(m, prefix):
    return [g for g in range(m.ngeom) if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "")
            .startswith(prefix)]


VARIANTS = [(k, k % TEAPOT_VARIANTS) for k in range(CUP_VARIANTS)]


def test_marker_ids_are_unique_and_in_the_dictionary():
    ids = marker_ids()
    assert len(ids) == len(set(ids)) and all(0 <= i < 50 for i in ids)  # DICT_4X4_50
    assert len(MARKERS["cup"]) >= 3 and len(MARKERS["teapot"]) >= 3


@pytest.mark.parametrize("cup,teapot", VARIANTS)
def test_markers_are_visual_only_and_clear_of_each_other_and_the_handles(cup, teapot):
    with_markers, d = _model(cup, teapot)
    without, _ = _model(cup, teapot, markers=False)
    # Nothing the physics reads changes: same bodies, masses, inertias, and the same
    # colliding geoms (the plates are extra geoms that collide with nothing).
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
        np.testing.assert_array_equal(getattr(with_markers, field), getattr(without, field), err_msg=field)
    assert with_markers.nbody == without.nbody and with_markers.nq == without.nq
    m = with_markers
    colliding = [np.flatnonzero(x.geom_contype | x.geom_conaffinity) for x in (m, without)]
    assert len(colliding[0]) == len(colliding[1]) and m.ngeom >= without.ngeom + len(marker_ids())
    for obj in ("cup", "teapot"):
        plates = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, marker_geom_name(obj, i))
                  for i, _ in MARKERS[obj]]
        assert min(plates) >= 0
        assert all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in plates)
        fromto = np.zeros(6)
        for a, b in itertools.combinations(plates, 2):  # neighbouring plates do not overlap
            assert mujoco.mj_geomDistance(m, d, a, b, 0.05, fromto) > 0.0, (obj, a, b)
        # the handle (and the teapot's spout) stay free: >= 4 mm from every plate
        for g in plates:
            for h in _geoms(m, f"{obj}_handle") + _geoms(m, f"{obj}_spout"):
                assert mujoco.mj_geomDistance(m, d, g, h, 0.05, fromto) > 0.004, (obj, g, h)
            # and each plate sits on the wall without sinking into it
            for w in _geoms(m, f"{obj}_wall") + _geoms(m, f"{obj}_pot"):
                assert mujoco.mj_geomDistance(m, d, g, w, 0.05, fromto) >= 0.0, (obj, g, w)


def _bearing_to(env, obj, camera="front"):
    """Yaw that turns ``obj``'s +x (the cup's handle, the teapot's spout) toward ``camera``."""
    p_C = env.camera_info()[camera]["X_WC"][:3, 3]
    p_O = env.body_pose(obj)[:3, 3]
    return float(np.arctan2(p_C[1] - p_O[1], p_C[0] - p_O[0]))


@pytest.fixture(scope="module")
def tea_world():
    # The tea set's 2-3 cm markers are found reliably from the front camera at 1280x960
    # (docs/perception.md); 640x480 finds about half of them.
    env = TeaWorld(image_size=(960, 1280))
    env.reset(seed=0)
    return env


@pytest.mark.parametrize("turn_deg", [0.0, 90.0, -90.0])
def test_the_cup_is_tracked_where_its_old_marker_faced_away(tea_world, turn_deg):
    """The cup's original marker (id 1, opposite the handle) faces straight away from
    the front camera (handle toward it) or is edge-on (handle to either side): the
    earlier single-marker cup was lost there. Now its other markers are seen and the
    rendered front camera alone gives the cup's frames to a few mm / degrees."""
    from afford.perception.sim_adapter import SimMarkerPerception

    env = tea_world
    cup = env.body_pose("cup")
    env.physics.place_object("cup", cup[0, 3], cup[1, 3], _bearing_to(env, "cup") + np.radians(turn_deg))
    teapot = env.body_pose("teapot")
    # the teapot's original marker (id 3, on its -y side) faces away from the camera too
    env.physics.place_object("teapot", teapot[0, 3], teapot[1, 3], _bearing_to(env, "teapot") - np.pi / 2)
    env.physics.forward()
    perception = SimMarkerPerception(env, ("front",), min_side_px=6.0, upright_prior=True)
    tracked = perception.update(0.0)
    seen = {o.marker_id for o in perception.tracker.last_observations}
    assert 1 not in seen and 3 not in seen, seen  # the old markers would have lost them
    assert len(seen & {i for i, _ in MARKERS["cup"]}) >= 1
    for name in ("cup_handle", "cup_center", "teapot_handle", "teapot_base"):
        tp = tracked[name]
        assert tp.status == "tracking", (name, tp.reason)
        X_true = env.site_pose(name)
        pos_mm = 1000 * np.linalg.norm(tp.X_WA[:3, 3] - X_true[:3, 3])
        rot_deg = np.degrees(rotation_angle(tp.X_WA[:3, :3], X_true[:3, :3]))
        assert pos_mm < 6.0 and rot_deg < 3.0, (name, turn_deg, pos_mm, rot_deg)
