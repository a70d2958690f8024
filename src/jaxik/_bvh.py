"""BVH motion capture in and out: a BVH hierarchy as a `Skeleton`, its motion as a `Clip`.

What is read, and how (the convention of Blender's importer and of Holden's widely used
``BVH.py``):

- a joint's local rotation is the product of its rotation channels in the order they
  are listed (``Zrotation Xrotation Yrotation``: R = R_z·R_x·R_y), in degrees;
- a joint with three (or two) rotation channels becomes a ball joint, its q the
  rotation vector of R; one with one channel a hinge about that axis, its q the angle
  in radians; one with none is fixed and folds into its children's offsets;
- position channels give the joint's position in its parent's frame in place of its
  OFFSET: the ROOT's are the clip's root track (``Clip.root``); a JOINT's must be the
  same in every frame (a skeleton's bones are rigid), and replace its offset;
- an ``End Site`` becomes an effector named ``<joint>_end``, the point its OFFSET; a
  joint named in ``effectors`` becomes an effector at its pivot.

Files in the wild: CRLF or CR line ends, tabs, a BOM, trailing NUL bytes and blank
lines are read; a hierarchy that does not parse, a frame with the wrong number of
values or a non-number is a ``ValueError`` naming the line.
"""

import dataclasses
import math
import os
from collections.abc import Sequence

import numpy as np

_AXES = {"X": 0, "Y": 1, "Z": 2}


@dataclasses.dataclass(frozen=True)
class Clip:
    """A BVH clip in jaxik's layout: ``q`` (frames, n_dof) the skeleton's joint vectors
    (its root joint's rotation included), ``root`` (frames, 3) the root joint's pivot
    in the world per frame, ``frame_time`` in seconds."""

    q: np.ndarray
    root: np.ndarray
    frame_time: float

    @property
    def frames(self) -> int:
        return int(self.q.shape[0])


def _axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotations about a coordinate axis, (…, 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(np.shape(angle) + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., j, j] = c, c
    R[..., i, j], R[..., j, i] = -s, s
    return R


def _log(R: np.ndarray) -> np.ndarray:
    """The rotation vectors of rotation matrices (…, 3, 3), angle in [0, π]."""
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
    angle = np.arccos(cos)
    v = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1
    )
    s = np.sin(angle)
    small = s < 1e-6
    out = np.where(
        small[..., None], 0.5 * v, v * (angle / (2 * np.where(small, 1.0, s)))[..., None]
    )
    # near π the antisymmetric part vanishes: the axis from the symmetric part
    near_pi = angle > math.pi - 1e-3
    if near_pi.any():
        B = (R[near_pi] + np.eye(3)) / 2
        cols = np.argmax(np.einsum("...ii->...i", B), axis=-1)
        axis = B[np.arange(len(B)), :, cols]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        sign = np.sign(np.sum(axis * v[near_pi], -1))
        sign = np.where(sign == 0, 1.0, sign)
        out[near_pi] = axis * (angle[near_pi] * sign)[:, None]
    return out


def _exp(w: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation matrices of rotation vectors (…, 3)."""
    theta = np.linalg.norm(w, axis=-1)
    k = w / np.where(theta > 0, theta, 1.0)[..., None]
    K = np.zeros(w.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = k[..., 2], -k[..., 1], k[..., 0]
    s, c = np.sin(theta)[..., None, None], np.cos(theta)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


@dataclasses.dataclass
class _Node:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str]
    line: int
    end: np.ndarray | None = None  # its End Site's offset
    column: int = 0  # where its channels start in a frame


def _text(source) -> tuple[str, str]:
    """The BVH text and a name for messages: a path (str or PathLike) or the text."""
    if isinstance(source, os.PathLike) or (isinstance(source, str) and "\n" not in source
                                          and "HIERARCHY" not in source):  # fmt: skip
        path = os.fspath(source)
        try:
            with open(path, "rb") as f:
                raw = f.read()
        except OSError as e:
            raise ValueError(f"cannot read the BVH file {path!r}: {e.strerror}") from None
        return raw.decode("utf-8-sig", errors="replace"), path
    if isinstance(source, bytes):
        return source.decode("utf-8-sig", errors="replace"), "<bvh>"
    if not isinstance(source, str):
        raise TypeError(f"a BVH source is a path or its text, got {type(source).__name__}")
    return source, "<bvh>"


def _number(word: str, where: str) -> float:
    try:
        value = float(word)
    except ValueError:
        raise ValueError(f"{where}: {word!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: {word!r} is not finite")
    return value


def parse(source) -> tuple[list[_Node], np.ndarray, float]:
    """The hierarchy's nodes (parents first), the motion (frames, channels) and the
    frame time."""
    text, name = _text(source)
    text = text.replace("\x00", "").replace("\r\n", "\n").replace("\r", "\n").lstrip("\ufeff")
    lines = text.split("\n")
    tokens: list[tuple[str, int]] = []
    motion_at = None
    for no, line in enumerate(lines, 1):
        words = line.split()
        if words and words[0].upper() == "MOTION":
            motion_at = no
            break
        tokens.extend((w, no) for w in words)
    if not tokens or tokens[0][0].upper() != "HIERARCHY":
        raise ValueError(f"{name}: a BVH file starts with HIERARCHY")
    if motion_at is None:
        raise ValueError(f"{name}: no MOTION section")
    nodes: list[_Node] = []
    stack: list[int] = []  # open joints (-1: an End Site)
    pos = 1

    def take(what: str) -> tuple[str, int]:
        nonlocal pos
        if pos >= len(tokens):
            raise ValueError(f"{name}: the hierarchy ends early (expected {what})")
        pos += 1
        return tokens[pos - 1]

    def vector(where: int) -> np.ndarray:
        return np.array([_number(take("a number")[0], f"{name}:{where}") for _ in range(3)])

    pending: tuple[str, int, int] | None = None  # a joint whose block is about to open
    while pos < len(tokens):
        word, no = take("a keyword")
        key = word.upper()
        if key in ("ROOT", "JOINT"):
            if key == "ROOT" and (stack or nodes):
                raise ValueError(f"{name}:{no}: one ROOT per file (a second one here)")
            if key == "JOINT" and not stack:
                raise ValueError(f"{name}:{no}: JOINT outside the ROOT's block")
            joint, _ = take("a joint name")
            parent = stack[-1] if stack else -1
            if parent == -2:
                raise ValueError(f"{name}:{no}: a JOINT inside an End Site")
            pending = (joint, parent, no)
        elif key == "END":
            site, _ = take("Site")
            if site.upper() != "SITE":
                raise ValueError(f"{name}:{no}: expected 'End Site', got 'End {site}'")
            if not stack or stack[-1] < 0:
                raise ValueError(f"{name}:{no}: an End Site outside a joint")
            pending = ("", stack[-1], no)
        elif key == "{":
            if pending is None:
                raise ValueError(f"{name}:{no}: '{{' without a ROOT, JOINT or End Site")
            joint, parent, at = pending
            pending = None
            if joint:
                nodes.append(_Node(joint, parent, np.zeros(3), [], at))
                stack.append(len(nodes) - 1)
            else:
                stack.append(-2 - parent)  # an End Site of `parent`
        elif key == "}":
            if not stack:
                raise ValueError(f"{name}:{no}: '}}' closes nothing")
            stack.pop()
        elif key == "OFFSET":
            if not stack:
                raise ValueError(f"{name}:{no}: OFFSET outside a joint")
            v = vector(no)
            if stack[-1] >= 0:
                nodes[stack[-1]].offset = v
            else:
                owner = nodes[-2 - stack[-1]]
                if owner.end is not None:
                    raise ValueError(f"{name}:{no}: joint {owner.name!r} has two End Sites")
                owner.end = v
        elif key == "CHANNELS":
            if not stack or stack[-1] < 0:
                raise ValueError(f"{name}:{no}: CHANNELS outside a joint")
            count_word, _ = take("a channel count")
            try:
                count = int(count_word)
            except ValueError:
                raise ValueError(f"{name}:{no}: {count_word!r} is not a channel count") from None
            chans = [take("a channel")[0] for _ in range(count)]
            for c in chans:
                if (
                    len(c) != 9
                    or c[0].upper() not in _AXES
                    or c[1:].lower() not in ("position", "rotation")
                ):
                    raise ValueError(f"{name}:{no}: unknown channel {c!r}")
            node = nodes[stack[-1]]
            node.channels = [c[0].upper() + c[1:].lower() for c in chans]
        else:
            raise ValueError(f"{name}:{no}: unexpected {word!r} in the hierarchy")
    if stack:
        raise ValueError(f"{name}: the hierarchy has an unclosed block")
    if not nodes:
        raise ValueError(f"{name}: the hierarchy has no ROOT")
    column = 0
    for node in nodes:
        node.column = column
        column += len(node.channels)
    _, frame_time, rows = _motion(lines[motion_at:], motion_at, name, column)
    return nodes, rows, frame_time


def _motion(lines: list[str], start: int, name: str, width: int):
    body = [(no, ln.strip()) for no, ln in enumerate(lines, start + 1) if ln.strip()]
    if len(body) < 2:
        raise ValueError(f"{name}: MOTION needs 'Frames:' and 'Frame Time:' lines")
    (n1, l1), (n2, l2) = body[0], body[1]
    if not l1.lower().startswith("frames:"):
        raise ValueError(f"{name}:{n1}: expected 'Frames: N', got {l1!r}")
    if not l2.lower().replace(" ", "").startswith("frametime:"):
        raise ValueError(f"{name}:{n2}: expected 'Frame Time: t', got {l2!r}")
    try:
        frames = int(l1.split(":", 1)[1])
    except ValueError:
        raise ValueError(f"{name}:{n1}: the frame count must be an integer") from None
    frame_time = _number(l2.split(":", 1)[1].strip(), f"{name}:{n2}")
    if frame_time <= 0:
        raise ValueError(f"{name}:{n2}: the frame time must be > 0, got {frame_time}")
    data = body[2:]
    if len(data) != frames:
        raise ValueError(f"{name}: 'Frames: {frames}' but {len(data)} frame line(s) follow")
    rows = np.zeros((frames, width))
    for i, (no, line) in enumerate(data):
        words = line.split()
        if len(words) != width:
            raise ValueError(f"{name}:{no}: a frame has {len(words)} values, the hierarchy {width}")
        rows[i] = [_number(w, f"{name}:{no}") for w in words]
    return frames, frame_time, rows


def read(source, *, effectors: Sequence[str] | None = None):
    """The joints and effectors of `Skeleton.build` and the `Clip` of a BVH file or
    text (module docstring)."""
    nodes, motion, frame_time = parse(source)
    F = motion.shape[0]
    joints: list[dict] = []
    kept: dict[int, str] = {}  # node → the joint it became (fixed nodes: none)
    shift: dict[int, np.ndarray] = {}  # a fixed node's offset from its kept ancestor
    owner: dict[int, int] = {}  # node → the kept node whose frame it moves with (−1: world)
    q_cols: list[np.ndarray] = []
    root_track = np.zeros((F, 3))
    for i, node in enumerate(nodes):
        rot = [c for c in node.channels if c.endswith("rotation")]
        posc = [c for c in node.channels if c.endswith("position")]
        col = {c: node.column + j for j, c in enumerate(node.channels)}
        offset = node.offset.copy()
        if posc:
            values = np.zeros((F, 3))
            for c in posc:
                values[:, _AXES[c[0]]] = motion[:, col[c]]
            if node.parent < 0:  # the root's track; the skeleton keeps its OFFSET
                root_track = _track(values, offset, posc)
            elif F and not np.allclose(values, values[:1], atol=1e-9):
                raise ValueError(
                    f"joint {node.name!r} (line {node.line}) has position channels that change "
                    "over the clip: a skeleton's bones are rigid"
                )
            elif F:  # constant: they replace its OFFSET on their axes
                for c in posc:
                    offset[_AXES[c[0]]] = values[0, _AXES[c[0]]]
        elif node.parent < 0:
            root_track = np.broadcast_to(offset, (F, 3)).copy()
        parent_kept = owner.get(node.parent, -1) if node.parent >= 0 else -1
        base = shift.get(node.parent, np.zeros(3)) if node.parent >= 0 else np.zeros(3)
        if not rot and node.parent >= 0:  # fixed: its children move with its parent
            owner[i] = parent_kept
            shift[i] = base + offset
            continue
        if rot and len(rot) != len(set(c[0] for c in rot)):
            raise ValueError(f"joint {node.name!r} (line {node.line}): a rotation axis twice")
        R = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
        for c in rot:
            R = R @ _axis_rotation(_AXES[c[0]], np.radians(motion[:, col[c]]))
        spec = dict(name=node.name, parent=None if parent_kept < 0 else kept[parent_kept],
                    offset=base + offset)  # fmt: skip
        if len(rot) == 1:
            axis = np.zeros(3)
            axis[_AXES[rot[0][0]]] = 1.0
            spec.update(type="H", axis=axis)
            q_cols.append(np.radians(motion[:, col[rot[0]]])[:, None])
        else:
            spec.update(type="B")
            q_cols.append(_log(R) if F else np.zeros((0, 3)))
        joints.append(spec)
        kept[i] = node.name
        owner[i] = i
        shift[i] = np.zeros(3)
    if not joints:
        raise ValueError("the BVH hierarchy has no joint that rotates")
    ends: dict[str, tuple[str, np.ndarray]] = {}
    for i, node in enumerate(nodes):
        if node.end is not None:
            o = owner[i]
            if o < 0:
                continue
            ends[f"{node.name}_end"] = (kept[o], shift[i] + node.end)
    for joint in effectors or ():
        match = [i for i, nd in enumerate(nodes) if nd.name == joint]
        if not match:
            raise ValueError(f"effector joint {joint!r} is not in the BVH hierarchy")
        o = owner[match[0]]
        ends[joint] = (kept[o], shift[match[0]])
    if not ends:
        raise ValueError("the BVH hierarchy has no End Site: name effector joints (effectors=)")
    q = np.concatenate(q_cols, axis=1) if q_cols else np.zeros((F, 0))
    return joints, ends, Clip(q=q, root=root_track, frame_time=frame_time)


def _track(values: np.ndarray, offset: np.ndarray, posc: list[str]) -> np.ndarray:
    """The root's position per frame: its position channels, its OFFSET on the axes
    without one."""
    out = np.broadcast_to(offset, values.shape).copy()
    for c in posc:
        out[:, _AXES[c[0]]] = values[:, _AXES[c[0]]]
    return out


def _zxy(R: np.ndarray) -> np.ndarray:
    """Angles (z, x, y) in degrees with R = R_z·R_x·R_y."""
    x = np.arcsin(np.clip(R[..., 2, 1], -1.0, 1.0))
    y = np.arctan2(-R[..., 2, 0], R[..., 2, 2])
    z = np.arctan2(-R[..., 0, 1], R[..., 1, 1])
    return np.degrees(np.stack([z, x, y], -1))


def write_bvh(path, skeleton, q, root=None, frame_time: float = 1 / 30) -> None:
    """A BVH file of ``skeleton`` moving through ``q`` (frames, n_dof) or (frames, n, 3),
    its root joint's pivot at ``root`` (frames, 3; default: where the skeleton has it):
    a ball (and a hinge about an axis other than x, y or z) as three rotation channels
    (Z X Y), a hinge about a coordinate axis as one, the root with three position
    channels first, a slide as position channels; an effector on a joint without
    children as its End Site."""
    if getattr(skeleton, "effector_names", None) is None:  # (a Skeleton: `_skeleton` reads us)
        raise TypeError(f"write_bvh writes a jaxik.Skeleton, got {type(skeleton).__name__}")
    if frame_time <= 0 or not math.isfinite(frame_time):
        raise ValueError(f"frame_time must be > 0, got {frame_time}")
    q = np.asarray(q, np.float64)
    n = skeleton.n_joints
    if q.ndim == 2 and q.shape[1:] == (skeleton.n_dof,):
        idx = skeleton._flat_index()
        full = np.zeros((q.shape[0], 3 * n))
        full[:, idx] = q
        qp = full.reshape(-1, n, 3)
    elif q.ndim == 3 and q.shape[1:] == (n, 3):
        qp = q
    else:
        raise ValueError(
            f"q must have shape (frames, {skeleton.n_dof}) or (frames, {n}, 3), got {q.shape}"
        )
    if not np.isfinite(qp).all():
        raise ValueError("q must be finite")
    F = qp.shape[0]
    parents = skeleton.parents
    if sum(p < 0 for p in parents) != 1:
        raise ValueError("a BVH file has one ROOT: this skeleton has several root joints")
    offsets = np.asarray(skeleton.offsets, np.float64)
    axes = np.asarray(skeleton.axes, np.float64)
    types = np.asarray(skeleton.joint_types)
    track = np.broadcast_to(offsets[0], (F, 3)) if root is None else np.asarray(root, np.float64)
    if track.shape != (F, 3) or not np.isfinite(track).all():
        raise ValueError(f"root must be finite with shape ({F}, 3), got {np.shape(root)}")
    children = {i: [c for c, p in enumerate(parents) if p == i] for i in range(n)}
    end_of = {}
    for k, j in enumerate(skeleton.effector_joints):
        if not children[j] and j not in end_of:
            end_of[j] = np.asarray(skeleton.points[k], np.float64)
    columns: list[np.ndarray] = []
    out: list[str] = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        pad = "\t" * depth
        kind = "ROOT" if parents[i] < 0 else "JOINT"
        out.append(f"{pad}{kind} {skeleton.joint_names[i]}")
        out.append(pad + "{")
        o = offsets[i]
        out.append(f"{pad}\tOFFSET {o[0]:.9g} {o[1]:.9g} {o[2]:.9g}")
        if types[i] == 1:  # a slide: its position channels (no rotation)
            where = o + qp[:, i, :1] * axes[i]
            if parents[i] < 0:
                where = track + qp[:, i, :1] * axes[i]
            out.append(
                f"{pad}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            )
            columns.extend([where, np.zeros((F, 3))])
        else:
            position = "Xposition Yposition Zposition " if parents[i] < 0 else ""
            along = np.flatnonzero(np.abs(np.abs(axes[i]) - 1.0) < 1e-12)
            if types[i] == 0 and len(along) == 1:  # a hinge about a coordinate axis
                a = int(along[0])
                angles = np.degrees(qp[:, i, :1] * np.sign(axes[i, a]))
                rotation = f"{'XYZ'[a]}rotation"
            else:  # a ball, or a hinge about another axis: three channels
                w = qp[:, i] if types[i] == 2 else qp[:, i, :1] * axes[i]
                angles, rotation = _zxy(_exp(w)), "Zrotation Xrotation Yrotation"
            count = len((position + rotation).split())
            out.append(f"{pad}\tCHANNELS {count} {position}{rotation}")
            if parents[i] < 0:
                columns.append(track)
            columns.append(angles)
        for c in children[i]:
            emit(c, depth + 1)
        if i in end_of:
            e = end_of[i]
            out.extend(
                [
                    f"{pad}\tEnd Site",
                    pad + "\t{",
                    f"{pad}\t\tOFFSET {e[0]:.9g} {e[1]:.9g} {e[2]:.9g}",
                    pad + "\t}",
                ]
            )
        out.append(pad + "}")

    emit(0, 0)
    data = np.concatenate(columns, axis=1) if columns else np.zeros((F, 0))
    out += ["MOTION", f"Frames: {F}", f"Frame Time: {frame_time:.9g}"]
    out += [" ".join(f"{v:.9g}" for v in row) for row in data]
    tmp = f"{os.fspath(path)}.part"
    with open(tmp, "w", newline="\n") as f:
        f.write("\n".join(out) + "\n")
    os.replace(tmp, path)
