"""Measure dataset write/read/check/window speed on synthetic episodes.

    PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/data_io.py --episodes 50 --steps 200
    PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/data_io.py --episodes 5 --steps 86 --images 240x320

``--images HxW`` adds two cameras (``front``, ``wrist``) of moving colour gradients with
noise, as ``afford collect --images`` stores them.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from afford.data import Dataset, load_training_windows, make_synthetic_episode, write_episodes
from afford.data.check import check_dataset


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--steps", type=int, default=200, help="steps per episode (2 sub-tasks)")
    ap.add_argument("--images", metavar="HxW", help="also two cameras of this size")
    a = ap.parse_args(argv)
    eps = [make_synthetic_episode(i, tasks=("T1", "T2"), steps_per_task=a.steps // 2)
           for i in range(a.episodes)]
    if a.images:
        h, w = (int(x) for x in a.images.lower().split("x"))
        rng = np.random.default_rng(0)
        yy, xx = np.mgrid[0:h, 0:w]
        for ep in eps:
            ep.images = {cam: np.stack([np.clip(np.stack([(xx + 3 * t + k) % 256, (yy + 2 * t) % 256,
                                                          np.full_like(xx, 90 + k)], -1)
                                                + rng.normal(0, 3, (h, w, 3)), 0, 255).astype(np.uint8)
                                        for t in range(ep.length)]) for k, cam in enumerate(("front", "wrist"))}
    n = sum(e.length for e in eps)
    with tempfile.TemporaryDirectory() as d:
        root = Path(d) / "ds"
        t = time.perf_counter()
        write_episodes(root, eps)
        tw = time.perf_counter() - t
        size = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
        t = time.perf_counter()
        back = list(Dataset(root))
        tr = time.perf_counter() - t
        assert sum(e.length for e in back) == n
        t = time.perf_counter()
        problems = check_dataset(root)
        tc = time.perf_counter() - t
        assert not problems, problems[:3]
        t = time.perf_counter()
        w = load_training_windows(root, "oriented", task="T2", noise_copies=0)
        tl = time.perf_counter() - t
        t = time.perf_counter()
        w5 = load_training_windows(root, "oriented", task="T2", noise_copies=5)
        tl5 = time.perf_counter() - t
    print(f"{a.episodes} episodes, {n} steps, {size / 1e6:.2f} MB on disk ({size / n:.0f} B/step)")
    print(f"write  {tw:.3f} s  ({n / tw:,.0f} steps/s, {tw / a.episodes * 1e3:.1f} ms/episode incl. fsync)")
    print(f"read   {tr:.3f} s  ({n / tr:,.0f} steps/s)")
    print(f"check  {tc:.3f} s  ({n / tc:,.0f} steps/s)")
    print(f"windows oriented T2: {len(w)} in {tl:.3f} s; with 5 noisy copies: {len(w5)} in {tl5:.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
