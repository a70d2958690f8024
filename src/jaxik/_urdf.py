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

_MOVING = {"revolute": "H", "continuous": "H", "prismatic": "P"}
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


def parse(source, *, tip: str, base: str | None = None) -> Chain:
    """The serial chain from ``base`` (default: the root link) to ``tip`` of a URDF."""
    root = _root(source)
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
    for role, wanted in (("tip", tip), ("base", base)):
        if wanted is not None and wanted not in known:
            raise ValueError(f"{role} link {wanted!r} is not in the URDF (links: {sorted(known)})")
    path: list[ET.Element] = []
    link: str = tip
    while link != base and link in by_child:
        j = by_child[link]
        path.append(j)
        link = j.find("parent").get("link", "")  # type: ignore[union-attr]
        if len(path) > len(by_child):
            raise ValueError("the URDF's joints form a cycle")
    if base is not None and link != base:
        raise ValueError(f"link {base!r} is not on the path from the root to {tip!r}")
    path.reverse()

    C = np.eye(3)
    pending = np.zeros(3)
    base_pos: np.ndarray | None = None
    code, names, axes, offsets, lower, upper = [], [], [], [], [], []
    for j in path:
        name, kind = j.get("name", "?"), j.get("type")
        where = f"joint {name!r} ({kind})"
        if kind in _REFUSED:
            raise ValueError(
                f"{where}: {kind} joints are not supported (a serial chain of "
                "revolute, continuous, prismatic and fixed joints)"
            )
        if kind not in _MOVING and kind != "fixed":
            raise ValueError(f"{where}: unknown joint type {kind!r}")
        if j.find("mimic") is not None:
            raise ValueError(f"{where} mimics another joint: mimic joints are not supported")
        origin = j.find("origin")
        pending = pending + C @ _numbers(origin, "xyz", (0, 0, 0), where)
        C = C @ rpy_matrix(_numbers(origin, "rpy", (0, 0, 0), where))
        if kind == "fixed":
            continue
        axis = _numbers(j.find("axis"), "xyz", (1, 0, 0), where)
        axis = axis / max(np.max(np.abs(axis)), 1e-300)  # no overflow in the norm
        norm = np.linalg.norm(axis)
        if not norm > 0:
            raise ValueError(f"{where}: its axis must be non-zero")
        if base_pos is None:
            base_pos = pending
        else:
            offsets.append(pending)
        pending = np.zeros(3)
        axes.append(C @ (axis / norm))
        code.append(_MOVING[kind])
        names.append(name)
        if kind == "continuous":
            lower.append(-np.inf)
            upper.append(np.inf)
        else:
            lim = j.find("limit")
            lo, hi = _limit(lim, "lower", where), _limit(lim, "upper", where)
            if lo > hi:
                raise ValueError(f"{where}: lower limit {lo} > upper limit {hi}")
            lower.append(lo)
            upper.append(hi)
    if not code:
        raise ValueError(f"no revolute, continuous or prismatic joint between the base and {tip!r}")
    offsets.append(pending)
    return Chain(
        code="".join(code),
        names=tuple(names),
        axes=np.asarray(axes),
        links=np.asarray(offsets),
        lower=np.asarray(lower),
        upper=np.asarray(upper),
        base=np.asarray(base_pos),
        tip=C,
    )
