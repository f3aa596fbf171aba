"""How far does sampling's clip to [-1, 1] move "stay where you are"? (issue 15, item 1)

No training: for each evaluation start of a sub-task, the action chunk "hold the
current end-effector pose" is normalised, clipped to [-1, 1] as diffusers'
``clip_sample`` does to every denoised chunk, and mapped back. With min-max on every
dimension (the old normaliser) any pose outside the per-dimension range of the
training actions is projected into it, so even a perfect policy's "stay" becomes a
move; with the new one (positions with a margin, 6D rotations unscaled) it is kept
unless the position lies beyond the margin. Reports, per frame and layout, the
starts whose projected first target jumps more than 5 cm or turns more than 0.35 rad
(the safety filter's limits) and the median turn.

    PYTHONPATH=src python benchmarks/normaliser_projection.py --task T1 --demos 10 --episodes 20
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> int:
    from afford.bench.engine.pipeline import ensure_demos
    from afford.bench.start_states import start_poses
    from afford.data import Normalizer, load_training_windows
    from afford.evaluation import EVAL_SEED0
    from afford.frames import make_representation, rotation_angle
    from afford.frames.representations import ACTION_HORIZON

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--task", default="T1")
    p.add_argument("--demos", type=int, default=10)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--reprs", default="oriented,oriented_paper,affordance")
    p.add_argument("--cache", default=".cache/afford-bench")
    p.add_argument("--margin", type=float, default=None, help="position margin (default: the data recipe's)")
    args = p.parse_args()

    data = ensure_demos(args.cache, [args.task], args.demos, progress=False)
    print(f"{args.task}, {args.demos} demos, {args.episodes} starts per layout, margin {args.margin}; "
          "counts: first target > 5 cm or > 0.35 rad after the clip; median turn")
    print("| frame | layout | old: over limit | old: median turn | new: over limit | new: median turn |")
    print("|---|---|---|---|---|---|")
    for name in args.reprs.split(","):
        rep = make_representation(name)
        margin = {} if args.margin is None else {"position_margin": args.margin}
        w = load_training_windows(data, representation=name, task=args.task, episodes=args.demos, **margin)
        old = Normalizer.fit(w.actions)
        new = w.normalizers()[1]
        for layout in ("ind", "ood"):
            starts = start_poses(args.task, layout, range(EVAL_SEED0, EVAL_SEED0 + args.episodes))
            res = {"old": [], "new": []}
            for s in starts:
                anchor = rep.anchor(s["X_WA"], s["X_WT"][:3, 3])
                stay = rep.encode_actions(anchor, np.repeat(s["X_WE"][None], ACTION_HORIZON, 0),
                                          np.zeros(ACTION_HORIZON), np.zeros(ACTION_HORIZON),
                                          s["X_WA"], s["X_WE"])
                for key, norm in (("old", old), ("new", new)):
                    back = norm.unnormalize(np.clip(norm.normalize(stay), -1.0, 1.0))
                    X = rep.decode_actions(anchor, back, s["X_WA"], s["X_WE"]).X_WE[1]
                    jump = np.linalg.norm(X[:3, 3] - s["X_WE"][:3, 3])
                    turn = rotation_angle(X[:3, :3], s["X_WE"][:3, :3])
                    res[key].append((jump, turn))
            cells = []
            for key in ("old", "new"):
                a = np.array(res[key])
                over = int(np.sum((a[:, 0] > 0.05) | (a[:, 1] > 0.35)))
                cells += [f"{over}/{len(a)}", f"{np.degrees(np.median(a[:, 1])):.1f} deg"]
            print(f"| {name} | {layout} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
