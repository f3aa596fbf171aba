"""Top view of the layouts: where each one puts the objects around the robot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from afford.files import save_figure
from afford.sim.catalog import LAYOUTS, ROBUSTNESS
from afford.sim.layouts import sample_layout

COLOURS = {"cup": "tab:blue", "saucer": "tab:orange", "teapot": "tab:green",
           "place": "tab:olive", "bowl": "tab:purple", "spoon": "tab:pink"}


def plot_layouts(out, samples: int = 300, seed: int = 0) -> Path:
    """One panel per layout: ``samples`` drawn layouts' object centres (the homed robot
    base at the origin), with the ``ind`` regions' outline on every panel for reference."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.spatial import ConvexHull

    draws = {lay: [sample_layout(lay, np.random.default_rng(seed + i)) for i in range(samples)]
             for lay in LAYOUTS}
    fig, axes = plt.subplots(1, len(LAYOUTS), figsize=(4.2 * len(LAYOUTS), 4.6), sharey=True)
    for ax, lay in zip(axes, LAYOUTS, strict=True):
        for name, c in COLOURS.items():
            ind = np.array([L.poses[name][:2] for L in draws["ind"]])
            hull = ConvexHull(ind) if len(ind) >= 3 else None
            if hull is not None:
                ring = ind[np.append(hull.vertices, hull.vertices[0])]
                ax.plot(ring[:, 0], ring[:, 1], color=c, lw=0.8, ls="--")
            pts = np.array([L.poses[name][:2] for L in draws[lay]])
            ax.scatter(pts[:, 0], pts[:, 1], s=3, color=c, label=name, alpha=0.5)
        ax.scatter([0], [0], marker="s", color="k", s=40)
        ax.annotate("robot", (0.0, 0.0), (0.02, 0.02), fontsize=8)
        kind = "robustness" if lay in ROBUSTNESS else ("demonstrations" if lay == "ind" else "paper's OOD")
        ax.set_title(f"{lay} ({kind})")
        ax.set_aspect("equal")
        ax.set_xlim(-0.05, 0.85)
        ax.set_ylim(-0.65, 0.65)
        ax.set_xlabel("x (m, robot forward)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y (m)")
    axes[-1].legend(loc="lower right", fontsize=7, markerscale=3)
    fig.suptitle("object centres per layout (dashed: the demonstrations' ind regions)")
    return save_figure(fig, out, dpi=80)
