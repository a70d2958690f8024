"""Drawing an arm in 3D with matplotlib: links, joints marked by type, goal, trail."""

from collections.abc import Sequence

import numpy as np

JOINT_STYLE: dict[str, dict] = {
    "H": dict(marker="o", color="tab:blue", label="hinge"),
    "P": dict(marker="s", color="tab:orange", label="prismatic"),
    "B": dict(marker="o", color="tab:green", label="ball", markersize=11),
}


def draw_arm(ax, positions, code: str, goal=None, trail=None, title: str | None = None):
    """Draw one pose on a 3D axis: ``positions`` (n+1, 3), joint i at positions[i]."""
    P = np.asarray(positions)
    ax.plot(P[:, 0], P[:, 1], P[:, 2], "-", color="0.25", lw=4, solid_capstyle="round")
    seen = set()
    for i, c in enumerate(code):
        style = dict(JOINT_STYLE[c])
        label = style.pop("label")
        style.setdefault("markersize", 8)
        ax.plot(*P[i], ls="", label=None if c in seen else label, **style)
        seen.add(c)
    ax.plot(*P[-1], "X", color="black", markersize=8, label="end effector")
    if goal is not None:
        ax.plot(*np.asarray(goal), "*", color="red", markersize=14, label="goal")
    if trail is not None:
        T = np.asarray(trail)
        ax.plot(T[:, 0], T[:, 1], T[:, 2], ":", color="tab:red", lw=1.2)
    if title:
        ax.set_title(title, fontsize=10)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")


def set_equal_box(ax, points: Sequence, pad: float = 0.3):
    pts = np.concatenate([np.atleast_2d(np.asarray(p)) for p in points])
    lo, hi = pts.min(0), pts.max(0)
    centre = (lo + hi) / 2
    half = max((hi - lo).max() / 2 + pad, 0.5)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
