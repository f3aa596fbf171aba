"""What the T1 disturbance asks, done by the scripted demonstrator that taught the policy.

    PYTHONPATH=src MUJOCO_GL=egl python benchmarks/demonstrator_recovery.py --episodes 20

``afford bench disturbance`` turns the cup back once the learned T1 has turned it, let go
and risen over the rim, and counts how many disturbed episodes still finish T1 within the
sub-task's time limit (cup_rearrangement.toml: 30 s). This script runs the scripted T1
through the same disturbance hook (``afford.bench.engine.hooks.Disturbance``) on the same
seeds and layout, two ways:

- ``as recorded``: the demonstrator as it records (its plan is made once, at the start);
- ``re-planning``: the demonstrator plans T1 afresh from where the hand is once the cup
  has been turned back, as a person redoing the task would, toward the goal T1 began with
  (``afford.sim.demos.Demonstrator.replan``).

Each episode gets ``--long`` times the time limit; the table counts the disturbed episodes
that finished T1 within the limit and within the long budget, and how long finishing took.
(The rollout is deterministic and a budget only cuts it short, so an episode that finished
by the limit in the long run is the same episode under the limit; one whose success
predicate happened to hold at the limit while the demonstrator went on is not counted
there, so the first column is a lower bound.) It is the reference for the learned policy's
recoveries: a policy imitating this demonstrator cannot be expected to recover more often
or faster than the demonstrator does.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


class ReplanningDemonstrator:
    """``make_demonstrator(name, rng)``'s demonstrator, planned afresh
    (``Demonstrator.replan``) from the first observation that shows the object ``hook`` (a
    disturbance's ``on_tick``) moved."""

    def __init__(self, inner, hook):
        self.inner, self.hook = inner, hook
        self.replanned = False

    @property
    def done(self) -> bool:
        return self.inner.done

    def act(self, obs):
        if not self.replanned and self.hook.disturbed_at is not None:
            # The hook moved the object after the step that made ``obs``: hold the last
            # command for this tick, and plan from the next observation, which shows it moved.
            self.replanned = True
            self.inner.replan()  # toward the goal T1 began with
            return self.inner.X_last.copy(), float(np.clip(self.inner.g_last, 0.0, 1.0))
        return self.inner.act(obs)


def run(episodes: int, seed0: int, layout: str, budget_s: float) -> dict:
    """``{mode: [per-episode dict]}`` for both modes, each episode given ``budget_s``."""
    from afford.bench.engine.hooks import Disturbance
    from afford.sim import CONTROL_DT, TeaWorld, make_demonstrator
    from afford.sim.rollout import run_episode

    env = TeaWorld(layout=layout)
    out: dict = {}
    for mode in ("as recorded", "re-planning"):
        rows = out[mode] = []
        for seed in range(seed0, seed0 + episodes):
            hook = Disturbance.default("T1")()

            def actor(name, rng, hook=hook, replan=mode == "re-planning"):
                inner = make_demonstrator(name, rng)
                return ReplanningDemonstrator(inner, hook) if replan else inner

            r = run_episode(env, ("T1",), seed, make_actor=actor,
                            on_step=lambda _n, _prev, _X, _g, obs, hook=hook: hook(env, obs),
                            max_steps={"T1": int(round(budget_s / CONTROL_DT))})
            rows.append({"seed": seed, "disturbed_at_s": hook.disturbed_at, "outcome": r.outcomes["T1"],
                         "seconds": r.ticks["T1"] * CONTROL_DT})
    return out


def summarise(rows: list[dict], limit_s: float | None = None) -> dict:
    """Over the disturbed episodes of ``rows``: how many, how many finished (by ``limit_s``
    where given), the seconds those took (median, max)."""
    from afford.bench.engine.stats import wilson_interval

    hit = [r for r in rows if r["disturbed_at_s"] is not None]
    ok = [r["seconds"] for r in hit if r["outcome"] == "success" and (limit_s is None or r["seconds"] <= limit_s)]
    lo, hi = wilson_interval(len(ok), len(hit)) if hit else (float("nan"), float("nan"))
    return {"disturbed": len(hit), "finished": len(ok), "wilson95": [lo, hi],
            "median_s": float(np.median(ok)) if ok else None, "max_s": max(ok) if ok else None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20, help="episodes per row (evaluation seeds from --seed0)")
    ap.add_argument("--seed0", type=int, default=100_000, help="first evaluation seed (the benches' default)")
    ap.add_argument("--layout", default="ind", help="table layout (afford bench disturbance uses ind)")
    ap.add_argument("--limit", type=float, default=None,
                    help="T1's time limit in seconds (default: cup_rearrangement.toml's)")
    ap.add_argument("--long", type=float, default=3.0, help="the second budget, in multiples of the limit")
    ap.add_argument("--json", help="also write the episodes and the summary here")
    args = ap.parse_args()
    if args.episodes < 1 or args.long <= 1.0:
        ap.error("--episodes must be >= 1 and --long > 1")
    limit = args.limit
    if limit is None:
        from afford.compose import builtin_spec_path, load_spec

        spec = load_spec(builtin_spec_path("cup_rearrangement"), check_checkpoints=False)
        limit = next(s.time_limit for s in spec.subtasks if s.name == "T1")
    t0 = time.time()
    episodes = run(args.episodes, args.seed0, args.layout, limit * args.long)
    from afford.bench.engine.provenance import machine

    print(f"scripted T1 under the T1 disturbance, {args.layout}, seeds {args.seed0}-{args.seed0 + args.episodes - 1}, "
          f"{time.time() - t0:.0f} s on {machine()}")
    print(f"| demonstrator | disturbed | finished T1 by {limit:.0f} s | 95% interval | finished by {limit * args.long:.0f} s "
          "| seconds to finish (median, max) | outcomes |")
    print("|---|---|---|---|---|---|---|")
    summary = {}
    for mode, rows in episodes.items():
        short, s = summarise(rows, limit), summarise(rows)
        summary[mode] = {"limit_s": limit, "by_limit": short, "by_long": s}
        took = "-" if s["median_s"] is None else f"{s['median_s']:.1f}, {s['max_s']:.1f}"
        outcomes = {o: sum(r["outcome"] == o for r in rows if r["disturbed_at_s"] is not None)
                    for o in sorted({r["outcome"] for r in rows})}
        print(f"| {mode} | {s['disturbed']} | {short['finished']} | "
              f"[{100 * short['wilson95'][0]:.1f}, {100 * short['wilson95'][1]:.1f}]% | {s['finished']} | {took} | "
              f"{outcomes} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": machine(), "episodes": episodes, "summary": summary}, f, indent=1)


if __name__ == "__main__":
    main()
