"""Marker tracking of the cup and the teapot over their whole yaw range in TeaWorld.

    PYTHONPATH=src MUJOCO_GL=egl python benchmarks/marker_yaw_sweep.py --cups 0,5 --step 15

For each cup variant, from the layout of ``--seed``, the cup and the teapot are turned
in place through 360 deg (``--step``), the chosen cameras are rendered at ``--size``
and a fresh tracker (no history) gives the affordance poses, compared with the
simulator's. Prints, per object, in how many yaws it was tracked and the position /
rotation error of its handle frame (median, p95, max). ``--only-first-marker`` builds
the scene with each object's first marker alone (the cup's and the teapot's single
marker before they carried several), for comparison.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

OBJECTS = {"cup": "cup_handle", "teapot": "teapot_handle"}


def sweep(cup: int, step: float, size, cameras, seed: int) -> dict:
    from afford.frames import rotation_angle
    from afford.perception.sim_adapter import SimMarkerPerception
    from afford.sim import TeaWorld

    env = TeaWorld(cup=cup, image_size=size)
    env.reset(seed=seed)
    start = {o: env.body_pose(o).copy() for o in OBJECTS}
    out = {o: {"tracked": 0, "yaws": 0, "pos_mm": [], "rot_deg": []} for o in OBJECTS}
    for yaw in np.arange(0.0, 360.0, step):
        for o, X in start.items():
            base_yaw = np.arctan2(X[1, 0], X[0, 0])
            env.physics.place_object(o, X[0, 3], X[1, 3], base_yaw + np.radians(yaw))
        env.physics.forward()
        tracked = SimMarkerPerception(env, cameras, min_side_px=6.0, upright_prior=True).update(0.0)
        for o, aff in OBJECTS.items():
            r = out[o]
            r["yaws"] += 1
            tp = tracked[aff]
            if tp.status != "tracking":
                continue
            r["tracked"] += 1
            X_true = env.site_pose(aff)
            r["pos_mm"].append(1000 * float(np.linalg.norm(tp.X_WA[:3, 3] - X_true[:3, 3])))
            r["rot_deg"].append(float(np.degrees(rotation_angle(tp.X_WA[:3, :3], X_true[:3, :3]))))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cups", default="0,5", help="cup variants, comma separated")
    ap.add_argument("--step", type=float, default=15.0, help="yaw step in degrees")
    ap.add_argument("--size", default="960x1280", help="HEIGHTxWIDTH of the rendered images")
    ap.add_argument("--cameras", default="front", help="cameras, comma separated (front, side, wrist)")
    ap.add_argument("--seed", type=int, default=0, help="layout seed")
    ap.add_argument("--only-first-marker", action="store_true",
                    help="give the cup and the teapot only their first marker (the earlier scene)")
    ap.add_argument("--json", help="write the numbers to this file")
    args = ap.parse_args()
    if args.only_first_marker:
        from afford.sim import markers

        for o in OBJECTS:
            markers.MARKERS[o] = markers.MARKERS[o][:1]
    size = tuple(int(v) for v in args.size.split("x"))
    cameras = tuple(args.cameras.split(","))
    t0 = time.time()
    results = {}
    print("| cup | object | tracked | pos err median / p95 / max (mm) | rot err median / p95 / max (deg) |")
    print("|---|---|---|---|---|")
    for cup in (int(c) for c in args.cups.split(",")):
        res = sweep(cup, args.step, size, cameras, args.seed)
        results[cup] = res
        for o, r in res.items():
            if r["pos_mm"]:
                p, q = np.array(r["pos_mm"]), np.array(r["rot_deg"])
                err = (f"{np.median(p):.1f} / {np.percentile(p, 95):.1f} / {p.max():.1f} | "
                       f"{np.median(q):.2f} / {np.percentile(q, 95):.2f} / {q.max():.2f}")
            else:
                err = "- | -"
            print(f"| {cup} | {o} | {r['tracked']}/{r['yaws']} | {err} |")
    print(f"\n{time.time() - t0:.0f} s; cameras {cameras}, {size[1]}x{size[0]}, "
          f"{'first marker only' if args.only_first_marker else 'all markers'}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "results": results}, f, indent=1)


if __name__ == "__main__":
    main()
