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


def draw_skeleton(ax, points, parents, ends, goals=None, title: str | None = None):
    """Draw a tree on a 3D axis: ``points`` (n + k, 3) its n pivots then its k
    effectors, bones from each joint's parent and from each effector's joint."""
    P = np.asarray(points)
    n = len(parents)
    for i, p in enumerate(parents):
        if p >= 0:
            ax.plot(*P[[p, i]].T, "-", color="0.25", lw=3, solid_capstyle="round")
    for k, j in enumerate(ends):
        ax.plot(*P[[j, n + k]].T, "-", color="0.45", lw=2)
    ax.plot(*P[:n].T, "o", ls="", color="tab:green", markersize=4, label="joint")
    ax.plot(*P[n:].T, "X", ls="", color="black", markersize=7, label="effector")
    if goals is not None:
        ax.plot(*np.asarray(goals).T, "*", ls="", color="red", markersize=10, label="goal")
    if title:
        ax.set_title(title, fontsize=10)


def set_equal_box(ax, points: Sequence, pad: float = 0.3):
    pts = np.concatenate([np.atleast_2d(np.asarray(p)) for p in points])
    lo, hi = pts.min(0), pts.max(0)
    centre = (lo + hi) / 2
    half = max((hi - lo).max() / 2 + pad, 0.5)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)


def save_animation(stem: str, panels: Sequence[dict], *, fps: int = 20) -> list[str]:
    """Write ``stem``.gif (and ``stem``.mp4 where ffmpeg exists) with matplotlib's
    animation writers. Each panel is a dict with ``positions`` (T, n+1, 3), ``code``,
    ``goals`` (T, 3) and ``title`` (a chain: the goal and the end-effector trail drawn),
    or ``points`` (T, n + k, 3), ``parents``, ``ends`` (the effectors' joints), ``goals``
    (T, k', 3) or None and ``title`` (a skeleton); ``elev``, ``azim`` and ``vertical``
    (the up axis, default z) set a panel's view. Panels play side by side."""
    import matplotlib.pyplot as plt
    from matplotlib import animation

    frames = {len(p["positions"] if "positions" in p else p["points"]) for p in panels}
    if len(frames) != 1:
        raise ValueError(f"panels must have the same number of frames, got {sorted(frames)}")
    (T,) = frames
    fig = plt.figure(figsize=(4.2 * len(panels), 4.2))
    axes = [fig.add_subplot(1, len(panels), i + 1, projection="3d") for i in range(len(panels))]
    boxes = [
        [
            np.asarray(p["positions"] if "positions" in p else p["points"]).reshape(-1, 3),
            np.asarray(p["goals"] if p["goals"] is not None else np.zeros((1, 3))).reshape(-1, 3),
        ]
        for p in panels
    ]

    def draw(t):
        for ax, p, box in zip(axes, panels, boxes, strict=True):
            ax.cla()
            if "points" in p:  # a skeleton
                goals = None if p["goals"] is None else np.asarray(p["goals"])[t]
                draw_skeleton(ax, np.asarray(p["points"])[t], p["parents"], p["ends"], goals)
            else:
                P = np.asarray(p["positions"])
                goal = np.asarray(p["goals"])[t]
                draw_arm(ax, P[t], p["code"], goal=goal, trail=P[: t + 1, -1])
            ax.set_title(f"{p['title']}  (frame {t + 1}/{T})", fontsize=9)
            set_equal_box(ax, box, pad=0.2)
            up = p.get("vertical", "z")  # a BVH skeleton is y-up
            ax.view_init(elev=p.get("elev", 35), azim=p.get("azim", -60), vertical_axis=up)
            if p.get("elev") == 90:  # a top view: z says nothing
                ax.set_zticks([])
                ax.set_zlabel("")
        return []

    anim = animation.FuncAnimation(fig, draw, frames=T, blit=False)
    paths = [f"{stem}.gif"]
    anim.save(paths[0], writer=animation.PillowWriter(fps=fps), dpi=80)
    if animation.writers.is_available("ffmpeg"):
        paths.append(f"{stem}.mp4")
        anim.save(paths[1], writer=animation.FFMpegWriter(fps=fps), dpi=100)
    plt.close(fig)
    return paths
