"""Serial chains from URDF: the kinematic part of a robot file, read with the standard
library's XML parser.

Why not a URDF library: what a chain needs — links, and joints' type, parent, child,
``<origin xyz rpy>``, ``<axis>``, ``<limit>`` and ``<mimic>`` — is a handful of tags that
`xml.etree.ElementTree` reads completely; yourdfpy (PyRoki's choice) would add trimesh
and lxml for meshes jaxik never loads, and its lenient loading would hide the errors
this module reports.

A URDF joint j maps its parent link's frame to its child's as
Trans(xyzⱼ)·Rot(rpyⱼ)·Mⱼ(qⱼ), Mⱼ the motion about (hinge) or along (slide) its axis.
jaxik's arm has no rotation between joints; none is needed: with C the product of the
origin rotations so far, C·M(a) = M(Ca)·C and C·Trans(x) = Trans(Cx)·C, so every
origin rotation is carried on to the tip — each later axis and offset expressed in the
carried frame — and what is left at the end is the arm's ``tip`` rotation. Fixed joints
fold into the offsets the same way. The effector's pose equals the URDF's exactly; a
joint frame that `jaxik.frames` reports is the URDF link's rotation times Cᵀ.
"""

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

_MOVING = {"revolute": "H", "continuous": "H", "prismatic": "P", "spherical": "B"}
_REFUSED = {"floating", "planar"}


@dataclass(frozen=True)
class Chain:
    """What `jaxik.Arm.from_urdf` builds an arm from (float64, NumPy)."""

    code: str
    names: tuple[str, ...]  # the moving joints, base to tip (the order of q)
    axes: np.ndarray  # (n, 3), in the carried frame
    links: np.ndarray  # (n, 3): joint i's offset to the next joint (or to the tip)
    lower: np.ndarray  # (n,), ±inf for a continuous joint
    upper: np.ndarray
    base: np.ndarray  # (3,): joint 1's position
    tip: np.ndarray  # (3, 3): the carried rotation left at the tip


def rpy_matrix(rpy) -> np.ndarray:
    """URDF's fixed-axis roll–pitch–yaw: Rz(yaw)·Ry(pitch)·Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _root(source) -> ET.Element:
    """The <robot> element of a file path, XML text or bytes. A file is read as bytes and
    handed to the XML parser, which follows its declared encoding (UTF-16, ISO-8859-1,
    …) as pybullet's reader does; trailing NUL bytes of a UTF-8 file are dropped."""
    data: str | bytes
    if isinstance(source, ET.Element):  # parsed already
        return source
    if isinstance(source, bytes):
        data = source
    elif isinstance(source, str) and source.lstrip().startswith("<"):
        data = source
    elif isinstance(source, str | os.PathLike):
        if not os.path.isfile(source):
            raise ValueError(f"no URDF file at {os.fspath(source)!r}")
        with open(source, "rb") as f:
            data = f.read()
    else:
        kind = type(source).__name__
        raise TypeError(f"a URDF source is a file path, XML text or bytes, got {kind}")
    if isinstance(data, bytes) and not data.startswith((b"\xff\xfe", b"\xfe\xff")):
        data = data.rstrip(b"\x00")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as err:
        raise ValueError(f"the URDF is not valid XML: {err}") from None
    except (UnicodeError, LookupError) as err:
        raise ValueError(f"the URDF's text cannot be decoded: {err}") from None
    if root.tag != "robot":
        raise ValueError(f"a URDF's root element is <robot>, got <{root.tag}>")
    return root


def _numbers(el: ET.Element | None, attr: str, default: tuple, where: str) -> np.ndarray:
    if el is None or el.get(attr) is None:
        return np.asarray(default, np.float64)
    try:
        values = [float(v) for v in el.get(attr, "").split()]
    except ValueError:
        raise ValueError(f"{where}: {attr}={el.get(attr)!r} is not numbers") from None
    if len(values) != len(default) or not np.isfinite(values).all():
        raise ValueError(
            f"{where}: {attr} needs {len(default)} finite numbers, got {el.get(attr)!r}"
        )
    return np.asarray(values, np.float64)


def _limit(el: ET.Element | None, attr: str, where: str) -> float:
    if el is None or el.get(attr) is None:
        raise ValueError(f"{where} needs <limit {attr}=...> (URDF requires it for this type)")
    try:
        value = float(el.get(attr, ""))
    except ValueError:
        raise ValueError(f"{where}: limit {attr}={el.get(attr)!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: limit {attr} must be finite, got {value}")
    return value


def _graph(root: ET.Element) -> tuple[set[str], dict[str, ET.Element]]:
    """The URDF's links and, for each link that is one, the joint whose child it is."""
    links = [el.get("name", "") for el in root.findall("link")]
    if len(set(links)) != len(links):
        dup = sorted({n for n in links if links.count(n) > 1})
        raise ValueError(f"the URDF names link(s) {dup} more than once")
    known = set(links)
    by_child: dict[str, ET.Element] = {}
    for j in root.findall("joint"):
        name = j.get("name", "?")
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            raise ValueError(f"joint {name!r} needs a <parent link=...> and a <child link=...>")
        for role, el in (("parent", parent), ("child", child)):
            if el.get("link") not in known:
                missing = el.get("link")
                raise ValueError(f"joint {name!r}: its {role} link {missing!r} is not a link")
        c = child.get("link", "")
        if c in by_child:
            raise ValueError(
                f"link {c!r} is the child of joints {by_child[c].get('name')!r} and {name!r}: "
                "not a tree (a closed or branching chain)"
            )
        by_child[c] = j
    return known, by_child


def _parent_link(j: ET.Element) -> str:
    return j.find("parent").get("link", "")  # type: ignore[union-attr]


def _path(by_child: dict[str, ET.Element], link: str, base: str | None) -> list[ET.Element]:
    """The joints from ``base`` (default: the root) down to ``link``, in that order."""
    path: list[ET.Element] = []
    target = link
    while link != base and link in by_child:
        path.append(by_child[link])
        link = _parent_link(by_child[link])
        if len(path) > len(by_child):
            raise ValueError("the URDF's joints form a cycle")
    if base is not None and link != base:
        raise ValueError(f"link {base!r} is not on the path from the root to {target!r}")
    return path[::-1]


def _motion(j: ET.Element):
    """A joint's type letter (None: fixed), unit axis in its own frame and limits."""
    name, kind = j.get("name", "?"), j.get("type")
    where = f"joint {name!r} ({kind})"
    if kind in _REFUSED:
        raise ValueError(
            f"{where}: {kind} joints are not supported (revolute, continuous, prismatic, "
            "spherical and fixed joints; a skeleton's root='free' is a floating base)"
        )
    if kind not in _MOVING and kind != "fixed":
        raise ValueError(f"{where}: unknown joint type {kind!r}")
    if j.find("mimic") is not None:
        raise ValueError(f"{where} mimics another joint: mimic joints are not supported")
    if kind == "fixed":
        return None, None, None, None
    if kind == "spherical":  # pybullet's extension: no axis, no limit
        return "B", np.array([0.0, 0.0, 1.0]), -np.inf, np.inf
    axis = _numbers(j.find("axis"), "xyz", (1, 0, 0), where)
    axis = axis / max(np.max(np.abs(axis)), 1e-300)  # no overflow in the norm
    norm = np.linalg.norm(axis)
    if not norm > 0:
        raise ValueError(f"{where}: its axis must be non-zero")
    if kind == "continuous":
        return "H", axis / norm, -np.inf, np.inf
    lim = j.find("limit")
    lo, hi = _limit(lim, "lower", where), _limit(lim, "upper", where)
    if lo > hi:
        raise ValueError(f"{where}: lower limit {lo} > upper limit {hi}")
    return _MOVING[kind], axis / norm, lo, hi


@dataclass(frozen=True)
class Tree:
    """What `jaxik.Skeleton.from_urdf` builds a skeleton from: `Skeleton.build`'s
    joints and effectors, and each effector's carried frame rotation (float64)."""

    joints: list[dict]
    effectors: dict[str, tuple[str, np.ndarray]]
    tips: np.ndarray  # (k, 3, 3)


def _joint(j: ET.Element, C, pending, above, joints: list[dict]):
    """Carry the frame on through joint j, appending it to ``joints`` if it moves: its
    child link's (link, C, offset since the last moving joint, that joint)."""
    name = j.get("name", "?")
    letter, axis, lo, hi = _motion(j)
    origin = j.find("origin")
    where = f"joint {name!r} ({j.get('type')})"
    pending = pending + C @ _numbers(origin, "xyz", (0, 0, 0), where)
    C = C @ rpy_matrix(_numbers(origin, "rpy", (0, 0, 0), where))
    child = j.find("child").get("link", "")  # type: ignore[union-attr]
    if letter is None:
        return child, C, pending, above
    joint = dict(name=name, parent=above, type=letter, offset=pending, axis=C @ axis)
    if letter != "B":
        joint["limits"] = (lo, hi)
    joints.append(joint)
    return child, C, np.zeros(3), name


def parse_tree(source, *, effectors, base: str | None = None) -> Tree:
    """The moving joints of a URDF that move at least one of ``effectors`` (a name → a
    link, or (link, point in its frame)), parents before children, every origin
    rotation and fixed joint carried on down each branch (the module's rule)."""
    root = _root(source)
    known, by_child = _graph(root)
    if base is not None and base not in known:
        raise ValueError(f"base link {base!r} is not in the URDF (links: {sorted(known)})")
    if not isinstance(effectors, dict) or not effectors:
        raise TypeError("effectors must be a non-empty dict: name → link or (link, (x, y, z))")
    wanted: dict[str, tuple[str, np.ndarray]] = {}
    for name, where in effectors.items():
        link, point = (where, (0.0, 0.0, 0.0)) if isinstance(where, str) else where
        if link not in known:
            raise ValueError(f"effector {name!r}: link {link!r} is not in the URDF")
        point = np.asarray(point, np.float64)
        if point.shape != (3,) or not np.isfinite(point).all():
            raise ValueError(f"effector {name!r}: its point must be 3 finite numbers")
        wanted[str(name)] = (link, point)
    paths = {name: _path(by_child, link, base) for name, (link, _) in wanted.items()}
    used = {id(j) for path in paths.values() for j in path}
    below: dict[str, list[ET.Element]] = {}
    for j in root.findall("joint"):
        if id(j) in used:
            below.setdefault(_parent_link(j), []).append(j)
    # per link reached: (carried rotation C, offset since the last moving joint, that joint)
    state: dict[str, tuple[np.ndarray, np.ndarray, str | None]] = {}
    joints: list[dict] = []
    starts = [base] if base is not None else [_parent_link(p[0]) for p in paths.values() if p]
    for link in dict.fromkeys(starts):
        state[link] = (np.eye(3), np.zeros(3), None)
    stack = [
        (j, link) for link in reversed(dict.fromkeys(starts)) for j in below.get(link, [])[::-1]
    ]
    while stack:  # depth first, a limb's joints together, parents before children
        j, parent = stack.pop()
        child, *carried = _joint(j, *state[parent], joints)
        state[child] = tuple(carried)  # type: ignore[assignment]
        stack.extend((c, child) for c in below.get(child, [])[::-1])
    ends, tips = {}, []
    for name, (link, point) in wanted.items():
        C, pending, above = state.get(link, (np.eye(3), np.zeros(3), None))
        if above is None:
            raise ValueError(
                f"no revolute, continuous, prismatic or spherical joint between the base "
                f"and {link!r} (effector {name!r})"
            )
        ends[name] = (above, pending + C @ point)
        tips.append(C)
    return Tree(joints=joints, effectors=ends, tips=np.stack(tips))


def parse(source, *, tip: str, base: str | None = None) -> Chain:
    """The serial chain from ``base`` (default: the root link) to ``tip`` of a URDF: the
    tree of one effector at ``tip``'s origin."""
    root = _root(source)
    if tip not in _graph(root)[0]:
        raise ValueError(f"tip link {tip!r} is not in the URDF (links: {sorted(_graph(root)[0])})")
    tree = parse_tree(root, effectors={"tip": tip}, base=base)
    joints = tree.joints
    ((_, point),) = tree.effectors.values()
    lower = np.array([j.get("limits", (-np.inf, np.inf))[0] for j in joints])
    upper = np.array([j.get("limits", (-np.inf, np.inf))[1] for j in joints])
    return Chain(
        code="".join(j["type"] for j in joints),
        names=tuple(j["name"] for j in joints),
        axes=np.array([j["axis"] for j in joints]),
        links=np.array([j["offset"] for j in joints[1:]] + [point]),
        lower=lower,
        upper=upper,
        base=np.asarray(joints[0]["offset"]),
        tip=tree.tips[0],
    )


def effector_links(items) -> dict[str, str]:
    """The CLI's ``--effectors name=link,...`` as a mapping, or a ValueError naming the
    item that is not one name=link pair."""
    for item in items:
        if item.count("=") != 1 or not all(item.split("=")):
            raise ValueError(f"--effectors takes name=link pairs, got {item!r}")
    return dict(item.split("=") for item in items)
