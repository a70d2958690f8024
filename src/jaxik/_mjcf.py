"""A skeleton as MuJoCo's MJCF: one body per joint, nested by parent, at its pivot, with
no rotation of its own (jaxik's frames carry none); hinge, slide and ball joints with
their box and |ω| limits; each effector a site (its point, its frame rotation ``tips``).

A swing–twist limit has no MJCF form (MuJoCo's ball range is the |ω| cone): it is left
out and named in a comment. MuJoCo orders its qpos by the bodies' nesting (depth first),
a ball's as a quaternion (w, x, y, z) of exp(ω): `qpos_from_q` maps a pose.
"""

import math

import numpy as np

from ._so3 import wxyz_of_matrix

_KIND = {0: "hinge", 1: "slide", 2: "ball"}


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def _num(x) -> str:
    """The shortest text that reads back as the same float64."""
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


def to_mjcf(skeleton, name: str = "jaxik") -> str:
    """The MJCF text of ``skeleton`` (module docstring)."""
    types = np.asarray(skeleton.joint_types).tolist()
    axes = np.asarray(skeleton.axes, np.float64)
    offsets = np.asarray(skeleton.offsets, np.float64)
    lower, upper = np.asarray(skeleton.lower, np.float64), np.asarray(skeleton.upper, np.float64)
    ball = np.asarray(skeleton.ball_limit, np.float64)
    swing = np.asarray(skeleton.swing_limit, np.float64)
    twist = np.asarray(skeleton.twist_lower, np.float64)
    points, tips = np.asarray(skeleton.points, np.float64), np.asarray(skeleton.tips, np.float64)
    parents = skeleton.parents
    lines = [f'<mujoco model="{name}">', '  <compiler angle="radian"/>', "  <worldbody>"]

    def body(i: int, depth: int) -> None:
        pad = "  " * depth
        jname = skeleton.joint_names[i]
        lines.append(f'{pad}<body name="{jname}" pos="{_vec(offsets[i])}">')
        kind = _KIND[types[i]]
        attrs = f'name="{jname}" type="{kind}"'
        if kind != "ball":
            attrs += f' axis="{_vec(axes[i])}"'
            if np.isfinite(lower[i, 0]):
                attrs += f' limited="true" range="{_num(lower[i, 0])} {_num(upper[i, 0])}"'
        elif np.isfinite(ball[i]):
            attrs += f' limited="true" range="0 {_num(ball[i])}"'
        if kind == "ball" and (np.isfinite(swing[i]) or np.isfinite(twist[i])):
            lines.append(f"{pad}  <!-- {jname}: its swing–twist limit has no MJCF form -->")
        lines.append(f"{pad}  <joint {attrs}/>")
        lines.append(f'{pad}  <geom type="sphere" size="0.02" mass="1"/>')
        for k, j in enumerate(skeleton.effector_joints):
            if j == i:
                site = f'name="{skeleton.effector_names[k]}" pos="{_vec(points[k])}"'
                lines.append(f'{pad}  <site {site} quat="{_vec(wxyz_of_matrix(tips[k]))}"/>')
        for c, p in enumerate(parents):
            if p == i:
                body(c, depth + 1)
        lines.append(f"{pad}</body>")

    for i, p in enumerate(parents):
        if p < 0:
            body(i, 2)
    lines += ["  </worldbody>", "</mujoco>"]
    return "\n".join(lines) + "\n"


def qpos_from_q(skeleton, model, q) -> np.ndarray:
    """MuJoCo's qpos for jaxik's padded q (n, 3): θ, d, or exp(ω) as (w, x, y, z)."""
    q = np.asarray(q, np.float64)
    qpos = np.array(model.qpos0, np.float64)
    for i, jname in enumerate(skeleton.joint_names):
        adr = model.joint(jname).qposadr[0]
        if int(np.asarray(skeleton.joint_types)[i]) == 2:
            w = q[i]
            angle = float(np.linalg.norm(w))
            axis = w / angle if angle > 0 else np.zeros(3)
            qpos[adr : adr + 4] = [math.cos(angle / 2), *(math.sin(angle / 2) * axis)]
        else:
            qpos[adr] = q[i, 0]
    return qpos
