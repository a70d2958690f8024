"""A humanoid skeleton built in code: the tests', the docs' and the benchmark's body."""

from .._skeleton import Skeleton

#: The swing cone (radians) and twist range of the shoulders and hips.
_CONE, _TWIST = 1.6, (-0.8, 0.8)


def humanoid(dtype=None, limits: bool = True, root: str = "pinned") -> Skeleton:
    """A 20-joint humanoid with 5 effectors (head, hands, feet): ball joints at the
    pelvis (the root: pinned, or with ``root="free"`` on a floating base, `free_root`),
    spine (three), neck, head, clavicles, shoulders, wrists, hips and ankles; hinges at
    the knees (about x) and elbows (about y); 52 DoF (58 on a free root), 1.7 m tall
    standing at rest (+y up, facing +z). With ``limits``: boxes on the hinges,
    |ω| limits on the spine, neck, head, clavicles, wrists and ankles, swing–twist on the
    shoulders and hips (every kind jaxik has)."""

    def ball(name, parent, offset, **limit):
        return dict(name=name, parent=parent, type="B", offset=offset, **(limit if limits else {}))

    def hinge(name, parent, offset, axis, box):
        return dict(name=name, parent=parent, type="H", offset=offset, axis=axis,
                    limits=box if limits else None)  # fmt: skip

    joints = [
        ball("pelvis", None, (0, 1.0, 0), ball_limit=0.6),
        ball("spine", "pelvis", (0, 0.1, 0), ball_limit=0.5),
        ball("abdomen", "spine", (0, 0.12, 0), ball_limit=0.4),
        ball("chest", "abdomen", (0, 0.13, 0), ball_limit=0.5),
        ball("neck", "chest", (0, 0.25, 0), ball_limit=0.7),
    ]
    for side, x in (("l", 1.0), ("r", -1.0)):
        joints += [
            ball(f"{side}_clavicle", "chest", (0.05 * x, 0.2, 0), ball_limit=0.3),
            ball(f"{side}_shoulder", f"{side}_clavicle", (0.15 * x, 0, 0),
                 swing_limit=_CONE, twist_limits=_TWIST),
            hinge(f"{side}_elbow", f"{side}_shoulder", (0.28 * x, 0, 0), (0, 1, 0),
                  (-2.5, 0.0) if x > 0 else (0.0, 2.5)),
            ball(f"{side}_wrist", f"{side}_elbow", (0.25 * x, 0, 0), ball_limit=0.8),
            ball(f"{side}_hip", "pelvis", (0.1 * x, -0.05, 0), swing_limit=_CONE,
                 twist_limits=_TWIST),
            hinge(f"{side}_knee", f"{side}_hip", (0, -0.42, 0), (1, 0, 0), (0.0, 2.4)),
            ball(f"{side}_ankle", f"{side}_knee", (0, -0.42, 0), ball_limit=0.6),
        ]  # fmt: skip
    joints.append(ball("head", "neck", (0, 0.1, 0), ball_limit=0.5))
    effectors = {
        "head": ("head", (0, 0.15, 0.02)),
        "l_hand": ("l_wrist", (0.08, 0, 0)),
        "r_hand": ("r_wrist", (-0.08, 0, 0)),
        "l_foot": ("l_ankle", (0, -0.06, 0.12)),
        "r_foot": ("r_ankle", (0, -0.06, 0.12)),
    }
    return Skeleton.build(joints, effectors, root=root, dtype=dtype)
