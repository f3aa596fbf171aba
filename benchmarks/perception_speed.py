"""Marker tracker speed (and accuracy) on exact synthetic 640x480 renders.

    PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/perception_speed.py [--frames 200]

Measures ``AffordanceTracker.update`` (detection + IPPE + fusion) per camera image
with several markers in view, and the marker pose error against the exact truth
at a few camera distances. Prints a markdown table; ``--json PATH`` writes the numbers.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import cv2
import numpy as np
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from afford.frames import make_pose, rotation_angle
from afford.perception import (
    AffordanceTracker,
    ArucoMarkerDetector,
    MarkerLayout,
    PinholeCamera,
    look_at,
    solve_marker_pose,
)
from afford.perception.synthetic import render_marker_scene


def layout_with(n: int) -> MarkerLayout:
    objects = {
        f"obj{i}": {"markers": [{"id": i, "length": 0.05}], "affordances": [{"name": f"a{i}"}]}
        for i in range(n)
    }
    return MarkerLayout.from_dict({"objects": objects})


def speed(frames: int, n_markers: int) -> dict:
    layout = layout_with(n_markers)
    cams = [
        PinholeCamera.from_fov(640, 480, 45, look_at([0.25, -0.2, 0.45], [0, 0, 0]), name="left"),
        PinholeCamera.from_fov(640, 480, 45, look_at([-0.2, -0.25, 0.45], [0, 0, 0]), name="right"),
    ]
    rng = np.random.default_rng(0)
    sequences = []
    for k in range(20):  # 20 distinct scenes, replayed
        poses = [
            make_pose(Rotation.from_euler("z", rng.uniform(-180, 180), degrees=True).as_matrix(),
                      [0.08 * (i % 3) - 0.08 + 0.002 * k, 0.08 * (i // 3) - 0.04, 0.0])
            for i in range(n_markers)
        ]
        sequences.append({c.name: render_marker_scene(c, [(i, 0.05, p) for i, p in enumerate(poses)],
                                                      noise_std=2.0, rng=rng) for c in cams})
    tracker = AffordanceTracker(layout, cams)
    tracker.update(sequences[0], t=0.0)  # warm-up
    times = []
    for f in tqdm(range(frames), desc=f"tracker, {n_markers} markers x 2 cams"):
        t0 = time.perf_counter()
        out = tracker.update(sequences[f % len(sequences)], t=0.033 * (f + 1))
        times.append(time.perf_counter() - t0)
    lost = sum(v.lost for v in out.values())
    per_image = np.median(times) / len(cams)
    return {"markers": n_markers, "cameras": len(cams), "median_ms_per_update": 1e3 * np.median(times),
            "median_ms_per_image": 1e3 * per_image, "hz_per_camera": 1.0 / per_image,
            "lost_at_end": lost}


def accuracy(n: int) -> list[dict]:
    det = ArucoMarkerDetector()
    rows = []
    for dist in (0.3, 0.45, 0.6, 0.8):
        rng = np.random.default_rng(1)
        eye = np.array([0.3, -0.3, 0.8]) / np.linalg.norm([0.3, -0.3, 0.8]) * dist
        cam = PinholeCamera.from_fov(640, 480, 45, look_at(eye, [0, 0, 0]))
        pe, re, side, miss = [], [], [], 0
        for _ in range(n):
            R = Rotation.from_euler("xyz", [rng.uniform(-25, 25), rng.uniform(-25, 25),
                                            rng.uniform(-180, 180)], degrees=True).as_matrix()
            X = make_pose(R, [rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04), 0.0])
            d = det.detect(render_marker_scene(cam, [(3, 0.05, X)], noise_std=2.0, rng=rng))
            if not d:
                miss += 1
                continue
            sols = solve_marker_pose(d[0].corners, 0.05, cam)
            # Best of the two IPPE solutions (the tracker resolves the flip over time).
            Xs = [cam.X_WC @ s.X_CM for s in sols]
            Xe = min(Xs, key=lambda Y: rotation_angle(Y[:3, :3], X[:3, :3]))
            pe.append(1e3 * np.linalg.norm(Xe[:3, 3] - X[:3, 3]))
            re.append(np.rad2deg(rotation_angle(Xe[:3, :3], X[:3, :3])))
            side.append(d[0].side_px)
        rows.append({"distance_m": dist, "side_px": float(np.median(side)),
                     "pos_err_mm_median": float(np.median(pe)), "pos_err_mm_p95": float(np.percentile(pe, 95)),
                     "rot_err_deg_median": float(np.median(re)), "rot_err_deg_p95": float(np.percentile(re, 95)),
                     "missed": miss, "trials": n})
    return rows


def teaworld(n_scenes: int, cameras: tuple[str, ...], image_size=(480, 640)) -> dict:
    """Tracked affordances vs simulator truth in TeaWorld renders (static scenes)."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from afford.perception.sim_adapter import SimMarkerPerception
    from afford.sim import TeaWorld

    env = TeaWorld(image_size=image_size)
    per_aff: dict[str, dict] = {}
    for seed in tqdm(range(n_scenes), desc=f"TeaWorld {cameras}"):
        obs = env.reset(seed=seed)
        perception = SimMarkerPerception(env, cameras, min_side_px=6.0, upright_prior=True)
        tracked = perception.update(obs.t)
        for name, tp in tracked.items():
            if name not in obs.affordances:
                continue
            row = per_aff.setdefault(name, {"seen": 0, "pos_mm": [], "rot_deg": []})
            if tp.lost:
                continue
            X = obs.affordances[name]
            row["seen"] += 1
            row["pos_mm"].append(1e3 * float(np.linalg.norm(tp.X_WA[:3, 3] - X[:3, 3])))
            row["rot_deg"].append(float(np.rad2deg(rotation_angle(tp.X_WA[:3, :3], X[:3, :3]))))
    return {"cameras": list(cameras), "image_size": list(image_size), "scenes": n_scenes,
            "affordances": {k: {"seen": v["seen"],
                                "pos_mm_median": float(np.median(v["pos_mm"])) if v["pos_mm"] else None,
                                "rot_deg_median": float(np.median(v["rot_deg"])) if v["rot_deg"] else None}
                            for k, v in per_aff.items()}}


def icp(frames: int) -> dict:
    """ICP tracking of the test 'mug' (three boxes) in 320x240 MuJoCo renders."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from afford.perception.icp import ICPPoseTracker, ObjectModel, RGBDFrame
    from afford.perception.mujoco_scenes import MugScene, mug_boxes_in_O, pose

    scene = MugScene()
    tracker = ICPPoseTracker(ObjectModel.from_boxes(mug_boxes_in_O(), 4000))
    X = pose([0, 0, 0.05], [0, 0, 20])
    scene.set_pose(X)
    out, mask = scene.render("front")
    tracker.initialize(RGBDFrame(out.rgb, out.depth, 0.0, out.camera), mask, X)
    times, pe, re = [], [], []
    for k in tqdm(range(1, frames + 1), desc="ICP tracking"):
        X = pose([0.004 * k, 0.002 * k, 0.05], [0, 0, 20 - 1.5 * k])  # 4.5 mm, 1.5 deg a frame
        scene.set_pose(X)
        out, mask = scene.render("front")
        t0 = time.perf_counter()
        est = tracker.track(RGBDFrame(out.rgb, out.depth, 0.05 * k, out.camera), mask)
        times.append(time.perf_counter() - t0)
        pe.append(1e3 * np.linalg.norm(est.X_WO[:3, 3] - X[:3, 3]))
        re.append(np.rad2deg(rotation_angle(est.X_WO[:3, :3], X[:3, :3])))
    return {"frames": frames, "ms_per_frame": 1e3 * float(np.median(times)),
            "pos_err_mm_median": float(np.median(pe)), "pos_err_mm_max": float(np.max(pe)),
            "rot_err_deg_median": float(np.median(re)), "rot_err_deg_max": float(np.max(re)),
            "lost_frames": 0 if not est.lost else 1}


# Affordances a sub-task's demonstrator follows every tick (must be tracked, else hold),
# and ones it reads once when planning (must have been seen).
NEEDS = {"T1": ("cup_handle",), "T2": ("saucer_center",)}
NEEDS_ONCE = {"T1": (), "T2": ("cup_base",)}


class _TrackedDemo:
    """The demonstrator acting on tracked affordance poses (or the truth without
    ``stats["perception"]``); while an affordance it needs is lost it holds its last command,
    as the runner does. Tracking errors are sampled on the ticks it acts."""

    def __init__(self, demo, name, stats):
        self.demo, self.name, self.stats = demo, name, stats

    @property
    def done(self) -> bool:
        return self.demo.done

    def act(self, obs):
        st = self.stats
        if st["last"] is None:
            st["last"] = (obs.X_WE.copy(), float(obs.gripper > 0.5))
        seen = obs
        if st["perception"] is not None:
            tracked = st["perception"].update(obs.t)
            poses = {k: v.X_WA for k, v in tracked.items() if v.X_WA is not None}
            for k in NEEDS[self.name]:
                if k in poses and k in obs.affordances:
                    st["errs"].append(1e3 * np.linalg.norm(poses[k][:3, 3] - obs.affordances[k][:3, 3]))
            lost = any(k not in poses or tracked[k].lost for k in NEEDS[self.name]) \
                or any(k not in poses for k in NEEDS_ONCE[self.name])
            if lost:
                st["held"] += 1
                return st["last"]
            seen = type(obs)(**{**obs.__dict__, "affordances": {**obs.affordances, **poses}})
        st["last"] = self.demo.act(seen)
        return st["last"]


def rearrange(n_seeds: int, cameras: tuple[str, ...], image_size=(480, 640)) -> dict:
    """Cup rearrangement (T1 grasp the cup by its handle, T2 place it on the saucer) run
    by the scripted demonstrator, once on true affordance poses and once on poses from
    the marker tracker (rendered cameras). While an affordance the sub-task needs is
    lost, the arm holds its last target, as the runner does. A proxy for the paper's
    markers-vs-ground-truth comparison, which used trained policies."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from afford.perception.sim_adapter import SimMarkerPerception
    from afford.sim import TeaWorld
    from afford.sim.rollout import run_episode
    from afford.sim.subtasks import make_demonstrator

    env = TeaWorld(image_size=image_size)
    tasks = ("T1", "T2")
    rows = []
    for seed in tqdm(range(n_seeds), desc=f"cup rearrangement {cameras}"):
        for mode in ("truth", "markers"):
            stats = {"held": 0, "errs": [], "last": None, "perception": None}

            def start(_obs, mode=mode, stats=stats):  # perception sees the reset scene
                if mode == "markers":
                    stats["perception"] = SimMarkerPerception(env, cameras, min_side_px=6.0,
                                                              upright_prior=True)

            def actor(name, rng, stats=stats):
                return _TrackedDemo(make_demonstrator(name, rng=rng), name, stats)

            r = run_episode(env, tasks, seed, make_actor=actor, on_reset=start)
            outcome, held, errs = r.outcomes, stats["held"], stats["errs"]
            rows.append({"seed": seed, "mode": mode, "outcomes": outcome,
                         "success": r.success,
                         "held_ticks": held,
                         "pos_err_mm_median": float(np.median(errs)) if errs else None})
    summary = {m: sum(r["success"] for r in rows if r["mode"] == m) for m in ("truth", "markers")}
    return {"cameras": list(cameras), "image_size": list(image_size), "seeds": n_seeds,
            "successes": summary, "episodes": rows}


def _best_solution_error(sols, cam, X_true):
    Xs = [cam.X_WC @ sol.X_CM for sol in sols]
    X = min(Xs, key=lambda Y: rotation_angle(Y[:3, :3], X_true[:3, :3]))
    return (1e3 * np.linalg.norm(X[:3, 3] - X_true[:3, 3]),
            np.rad2deg(rotation_angle(X[:3, :3], X_true[:3, :3])))


def refinement() -> list[dict]:
    """Corner refinement variants on exact synthetic renders (0.45 and 0.6 m, 25 views
    each) and on MuJoCo-rendered textured plates (afford.perception.mujoco_scenes)."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads
    import mujoco

    from afford.perception import mujoco_scenes as plates
    from afford.perception.mujoco_camera import MujocoCameraRenderer

    def params(rel):
        p = cv2.aruco.DetectorParameters()
        p.cornerRefinementWinSize, p.relativeCornerRefinmentWinSize = (5, 0.3) if rel is None \
            else (10, rel)
        if rel is not None:
            p.cornerRefinementMaxIterations, p.cornerRefinementMinAccuracy = 100, 0.01
        return p

    variants = {
        "opencv subpix, default window 0.3": ArucoMarkerDetector(corner_refinement="subpix",
                                                                 parameters=params(None)),
        "opencv subpix, window 0.4": ArucoMarkerDetector(corner_refinement="subpix",
                                                         parameters=params(0.4)),
        "opencv subpix, window 0.7": ArucoMarkerDetector(corner_refinement="subpix",
                                                         parameters=params(0.7)),
        "opencv apriltag": ArucoMarkerDetector(corner_refinement="apriltag"),
        "edges (default)": ArucoMarkerDetector(),
    }
    model, data = plates.build()
    renderer = MujocoCameraRenderer(model, 640, 480)
    rows = []
    for label, det in tqdm(variants.items(), desc="corner refinement"):
        syn, tms = [], []
        for dist in (0.45, 0.6):
            rng = np.random.default_rng(1)
            eye = np.array([0.3, -0.3, 0.8]) / np.linalg.norm([0.3, -0.3, 0.8]) * dist
            cam = PinholeCamera.from_fov(640, 480, 45, look_at(eye, [0, 0, 0]))
            for _ in range(25):
                R = Rotation.from_euler("xyz", [rng.uniform(-25, 25), rng.uniform(-25, 25),
                                                rng.uniform(-180, 180)], degrees=True).as_matrix()
                X = make_pose(R, [rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04), 0.0])
                img = render_marker_scene(cam, [(3, 0.05, X)], noise_std=2.0, rng=rng)
                t0 = time.perf_counter()
                d = det.detect(img)
                tms.append(time.perf_counter() - t0)
                if d:
                    syn.append(_best_solution_error(solve_marker_pose(d[0].corners, 0.05, cam),
                                                    cam, X))
        mj = []
        rng = np.random.default_rng(0)
        for _ in range(6):
            for j in range(2):
                q = Rotation.from_euler("xyz", [rng.uniform(-15, 15), rng.uniform(-15, 15),
                                                rng.uniform(-180, 180)], degrees=True).as_quat()
                data.qpos[7 * j:7 * j + 7] = [-0.06 + 0.12 * j, 0, 0.02, q[3], q[0], q[1], q[2]]
            mujoco.mj_forward(model, data)
            for n in plates.CAMS:
                out = renderer.render(data, n, depth=False, segmentation=False)
                for d in det.detect(out.rgb):
                    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM,
                                            "card_a" if d.marker_id == 3 else "card_b")
                    X = make_pose(data.geom_xmat[gid].reshape(3, 3), data.geom_xpos[gid]) \
                        @ make_pose(np.eye(3), [0, 0, 0.002])
                    mj.append(_best_solution_error(
                        solve_marker_pose(d.corners, plates.L, out.camera), out.camera, X))
        syn, mj = np.array(syn), np.array(mj)
        rows.append({"variant": label, "synthetic_mm": float(np.median(syn[:, 0])),
                     "synthetic_deg": float(np.median(syn[:, 1])),
                     "mujoco_mm": float(np.median(mj[:, 0])), "mujoco_deg": float(np.median(mj[:, 1])),
                     "ms_per_image_1_marker": 1e3 * float(np.median(tms))})
    renderer.close()
    return rows


def icp_teaworld(seed: int = 0, every: int = 2, camera: str = "front",
                 image_size=(480, 640)) -> dict:
    """Marker-free tracking of the cup in TeaWorld while the scripted demonstrator grasps
    and places it (T1+T2): depth + segmentation mask of the cup from ``camera``, object
    model from the cup's MuJoCo geoms, ICP started 1 cm / 5 deg off the true pose."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    from afford.perception.icp import ICPPoseTracker, ObjectModel, RGBDFrame
    from afford.perception.mujoco_camera import MujocoCameraRenderer
    from afford.sim import TeaWorld
    from afford.sim.rollout import run_episode

    env = TeaWorld(image_size=image_size)
    env.reset(seed=seed, tasks=("T1", "T2"))
    m = env.model
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "cup")
    cup_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == bid]
    renderer = MujocoCameraRenderer(m, image_size[1], image_size[0])
    tracker = ICPPoseTracker(ObjectModel.from_mujoco_body(m, "cup", groups=(0,)))
    pe, re, times = [], [], []
    st = {"k": 0, "lost": 0, "started": False}

    def measure(_name, _obs, _X, _g, obs):
        st["k"] += 1
        if st["k"] % every:
            return
        r = renderer.render(env.data, camera)
        mask = np.isin(r.segmentation, cup_geoms)
        frame = RGBDFrame(r.rgb, r.depth, obs.t, r.camera)
        X_true = env.body_pose("cup")
        t0 = time.perf_counter()
        if not st["started"]:
            X0 = X_true @ make_pose(Rotation.from_euler("z", 5, degrees=True).as_matrix(),
                                    [0.01, 0.0, 0.0])
            est = tracker.initialize(frame, mask, X0)
            st["started"] = True
        else:
            est = tracker.track(frame, mask)
        times.append(time.perf_counter() - t0)
        st["lost"] += est.lost
        pe.append(1e3 * np.linalg.norm(tracker.X_WO[:3, 3] - X_true[:3, 3]))
        re.append(np.rad2deg(rotation_angle(tracker.X_WO[:3, :3], X_true[:3, :3])))

    run_episode(env, ("T1", "T2"), seed, on_step=measure)
    lost = st["lost"]
    renderer.close()
    return {"seed": seed, "frames": len(pe), "lost_frames": int(lost),
            "ms_per_frame": 1e3 * float(np.median(times)),
            "pos_err_mm_median": float(np.median(pe)), "pos_err_mm_p95": float(np.percentile(pe, 95)),
            "rot_err_deg_median": float(np.median(re)), "rot_err_deg_p95": float(np.percentile(re, 95))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--teaworld", type=int, default=0, metavar="N",
                    help="also measure tracked vs true affordances in N TeaWorld scenes")
    ap.add_argument("--icp", type=int, default=0, metavar="N", help="also time N ICP frames")
    ap.add_argument("--icp-teaworld", action="store_true",
                    help="also track the TeaWorld cup with ICP through a scripted T1+T2")
    ap.add_argument("--teaworld-size", default="480x640", help="render HxW for --teaworld")
    ap.add_argument("--rearrange", type=int, default=0, metavar="N",
                    help="also run N cup-rearrangement episodes, true vs marker-tracked poses")
    ap.add_argument("--rearrange-size", default="480x640", help="render HxW for --rearrange")
    ap.add_argument("--refinement", action="store_true",
                    help="also compare corner refinement variants (synthetic + MuJoCo renders)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    res = {"machine": platform.processor() or platform.machine(), "opencv": cv2.__version__,
           "speed": [speed(args.frames, n) for n in (1, 4, 6)], "accuracy": accuracy(args.trials)}
    if args.icp:
        res["icp"] = icp(args.icp)
    if args.refinement:
        res["refinement"] = refinement()
    if args.icp_teaworld:
        res["icp_teaworld"] = icp_teaworld()
    if args.rearrange:
        h, w = (int(x) for x in args.rearrange_size.lower().split("x"))
        res["rearrange"] = rearrange(args.rearrange, ("front", "side", "wrist"), (h, w))
    if args.teaworld:
        h, w = (int(x) for x in args.teaworld_size.lower().split("x"))
        res["teaworld"] = [teaworld(args.teaworld, c, (h, w)) for c in (("front",), ("front", "side"))]
    print("\n| markers | ms / update (2 cams) | ms / image | Hz per camera |")
    print("|---|---|---|---|")
    for r in res["speed"]:
        print(f"| {r['markers']} | {r['median_ms_per_update']:.2f} | {r['median_ms_per_image']:.2f} "
              f"| {r['hz_per_camera']:.0f} |")
    print("\n| distance (m) | marker side (px) | pos err median / p95 (mm) | rot err median / p95 (deg) | missed |")
    print("|---|---|---|---|---|")
    for r in res["accuracy"]:
        print(f"| {r['distance_m']} | {r['side_px']:.0f} | {r['pos_err_mm_median']:.2f} / "
              f"{r['pos_err_mm_p95']:.2f} | {r['rot_err_deg_median']:.2f} / {r['rot_err_deg_p95']:.2f} "
              f"| {r['missed']}/{r['trials']} |")
    if "icp" in res:
        r = res["icp"]
        print(f"\nICP (320x240 depth, stride 2): {r['ms_per_frame']:.1f} ms/frame; error median/max "
              f"{r['pos_err_mm_median']:.2f}/{r['pos_err_mm_max']:.2f} mm, "
              f"{r['rot_err_deg_median']:.2f}/{r['rot_err_deg_max']:.2f} deg over {r['frames']} frames")
    for tw in res.get("teaworld", []):
        print(f"\nTeaWorld, cameras {tw['cameras']}, {tw['image_size'][1]}x{tw['image_size'][0]}, "
              f"{tw['scenes']} scenes")
        print("| affordance | tracked in | pos err median (mm) | rot err median (deg) |")
        print("|---|---|---|---|")
        for k, v in tw["affordances"].items():
            pe = "-" if v["pos_mm_median"] is None else f"{v['pos_mm_median']:.1f}"
            re_ = "-" if v["rot_deg_median"] is None else f"{v['rot_deg_median']:.1f}"
            print(f"| {k} | {v['seen']}/{tw['scenes']} | {pe} | {re_} |")
    if "icp_teaworld" in res:
        r = res["icp_teaworld"]
        print(f"\nICP on the TeaWorld cup (T1+T2, seed {r['seed']}, {r['frames']} frames): "
              f"{r['ms_per_frame']:.1f} ms/frame, error median/p95 {r['pos_err_mm_median']:.2f}/"
              f"{r['pos_err_mm_p95']:.2f} mm, {r['rot_err_deg_median']:.2f}/"
              f"{r['rot_err_deg_p95']:.2f} deg, lost {r['lost_frames']} frames")
    if "refinement" in res:
        print("\n| corners | synthetic (mm, deg) | MuJoCo plates (mm, deg) | ms / image (1 marker) |")
        print("|---|---|---|---|")
        for r in res["refinement"]:
            print(f"| {r['variant']} | {r['synthetic_mm']:.2f}, {r['synthetic_deg']:.2f} | "
                  f"{r['mujoco_mm']:.2f}, {r['mujoco_deg']:.2f} | {r['ms_per_image_1_marker']:.2f} |")
    if "rearrange" in res:
        r = res["rearrange"]
        print(f"\nCup rearrangement (T1+T2, scripted demonstrator), {r['seeds']} seeds, cameras "
              f"{r['cameras']} at {r['image_size'][1]}x{r['image_size'][0]}: ground truth "
              f"{r['successes']['truth']}/{r['seeds']}, marker tracking "
              f"{r['successes']['markers']}/{r['seeds']}")
        for e in r["episodes"]:
            if e["mode"] == "markers":
                print(f"  seed {e['seed']}: {e['outcomes']}, held {e['held_ticks']} ticks, "
                      f"needed-affordance error median {e['pos_err_mm_median']} mm")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)


if __name__ == "__main__":
    main()
