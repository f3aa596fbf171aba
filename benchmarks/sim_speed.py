"""Speed of the tea world on one core: raw physics steps/s, physics+controller steps/s,
and 10 Hz control ticks/s (50 physics steps, OSC control, event monitoring, tea and
sugar bookkeeping and the scripted demonstrator), plus render frames/s. Times are CPU time of this process (time.process_time), so a
busy shared machine does not dilute them; they equal wall time on an idle core.

    PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/sim_speed.py [--ticks 600] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=600, help="control ticks to time (default 600)")
    ap.add_argument("--render", action="store_true", help="also time 320x240 renders")
    ap.add_argument("--physics-dt", type=float, default=0.002,
                    help="physics time step in s (default 0.002; 0.004 is the fast setting)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.ticks < 10:
        print("sim_speed: --ticks must be >= 10", file=sys.stderr)
        return 2
    import mujoco
    import numpy as np
    from tqdm import tqdm

    from afford.sim import TASK_ORDER, TeaWorld
    from afford.sim.rollout import run_episode

    env = TeaWorld(layout="ind", physics_dt=args.physics_dt)
    SUBSTEPS = env.substeps
    env.reset(seed=0)
    m, d = env.model, env.data
    # 1. raw physics of the full scene (arm holding still under gravity compensation)
    n_phys = 100 * SUBSTEPS
    t = time.process_time()
    for _ in range(n_phys):
        d.qfrc_applied[:7] = d.qfrc_bias[:7]
        mujoco.mj_step(m, d)
    raw = n_phys / (time.process_time() - t)
    # 2. physics + controller
    env.reset(seed=0)
    X = env.observe().X_WE
    p, R = X[:3, 3].copy(), X[:3, :3].copy()
    z = np.zeros(3)
    t = time.process_time()
    for _ in range(n_phys):
        d.ctrl[:7] = env.controller.torque(d, p, R, z, z)
        mujoco.mj_step(m, d)
    ctrl = n_phys / (time.process_time() - t)
    # 3. control ticks with the scripted demonstrator over the whole tea service, through
    # the one rollout loop: whole episodes of about 640 ticks, so the count may pass --ticks
    done, t_run = 0, 0.0
    wall0 = time.perf_counter()
    seed = 0
    bar = tqdm(total=args.ticks, desc="control ticks", file=sys.stderr, disable=None)

    def count(*_):
        nonlocal done
        done += 1
        bar.update(1)

    while done < args.ticks:
        t = time.process_time()
        run_episode(env, TASK_ORDER, seed, on_step=count)
        t_run += time.process_time() - t
        seed += 1
    bar.close()
    ticks = done / t_run
    wall = time.perf_counter() - wall0
    out = {
        "physics_steps_per_s": round(raw, 1),
        "physics_plus_controller_steps_per_s": round(ctrl, 1),
        "control_ticks_per_s": round(ticks, 1),
        "control_ticks_per_wall_s_incl_resets": round(done / wall, 1),
        "physics_dt_s": args.physics_dt,
        "physics_steps_per_tick": SUBSTEPS,
        "ticks_timed": done,
        "machine": platform.processor() or platform.machine(),
        "mujoco": mujoco.__version__,
    }
    if args.render:
        env.render("front")
        t = time.process_time()
        for _ in range(20):
            env.render("front")
        out["render_fps_320x240"] = round(20 / (time.process_time() - t), 1)
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:40s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
