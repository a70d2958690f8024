"""`jaxik view`: the report's interactive arm, or a robot's chain or a skeleton, in a
web browser, drawn with viser.

The viewer owns no IK logic: it draws a `Session` (`session.py`) and forwards the
user's edits to it. Each target is a drag gizmo — one per effector a target drives, with
rotation rings for a pose target, its orientation drawn as a frame beside the
effector's; each move solves one frame from the current pose, and a background loop
keeps solving (30 frames a second) while the model is still moving, so a
Jacobian-transpose arm closes its gap once the target stops.

Every callback runs under one lock and inside a guard: an exception (a bad limit typed
in, a replay without keys, a solver failure) is shown in the GUI's status line and
logged, never raised into viser, so the server keeps running.
"""

import contextlib
import errno
import math
import socket
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .. import _checks as checks
from .._joints import CODE
from .._so3 import wxyz_of_matrix as _wxyz
from .gate import Gate, guarding, is_loopback
from .session import BALL_KINDS, Session, live_solvers

#: Joint colours by type (hinge, prismatic, ball) — the legend in the GUI says the same.
COLORS = {"H": (52, 120, 230), "P": (40, 170, 80), "B": (240, 130, 40)}
_NAMES = {"H": "hinge", "P": "prismatic", "B": "ball"}
KEY_COLORS = {"start": (0, 190, 190), "end": (200, 80, 200)}


def _import_viser():
    try:
        import viser
    except ImportError:
        raise RuntimeError(
            "jaxik view needs the viewer extra: pip install -e '.[viewer]' (or 'jaxik[viewer]')"
        ) from None
    return viser


def _matrix(wxyz) -> np.ndarray:
    """The rotation matrix of a quaternion (w, x, y, z) (normalised first)."""
    w, x, y, z = np.asarray(wxyz, np.float64) / np.linalg.norm(wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _align(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector u to unit vector v."""
    c, axis = float(np.dot(u, v)), np.cross(u, v)
    s = float(np.linalg.norm(axis))
    if s < 1e-12:  # parallel, or opposite: a half turn about any axis normal to u
        if c > 0:
            return np.eye(3)
        n = np.cross(u, np.eye(3)[int(np.argmin(np.abs(u)))])
        n /= np.linalg.norm(n)
        return 2.0 * np.outer(n, n) - np.eye(3)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]) / s
    return np.eye(3) + s * K + (1 - c) * K @ K


#: The world's vertical, as viser takes it, and its unit vector.
UP_AXES = ("+y", "+z")
_UP = {"+y": np.array([0.0, 1.0, 0.0]), "+z": np.array([0.0, 0.0, 1.0])}


def tallest_axis(session: Session) -> str:
    """Of "+y" and "+z", the axis along which the session's model stands tallest in its
    current pose (a new session's: its rest pose): what `jaxik view --bvh` takes as a
    BVH file's vertical (y by convention; z where the file was written from a z-up
    model)."""
    p = session.positions
    return "+y" if np.ptp(p[:, 1]) >= np.ptp(p[:, 2]) else "+z"


def _extent(session: Session, up_axis: str) -> tuple[float, np.ndarray, float]:
    """A fixed model's size in the session's current pose (when the scene is built: its
    home): the farthest a joint or an effector is from the first pivot (an arm: its
    reach), the centre of its box, and the height of its lowest point along ``up_axis``
    (where the grid goes)."""
    p = session.positions
    if session.effector_names is None:
        reach = float(session.model.reach())  # type: ignore[attr-defined]
        return reach, np.zeros(3), 0.0
    up = _UP[up_axis]
    reach = max(float(np.linalg.norm(p - p[0], axis=1).max()), 1e-9)
    return reach, (p.min(0) + p.max(0)) / 2.0, float((p @ up).min())


#: The axis of each joint shape as viser draws it: a hinge's disc about z, a slider's
#: block along y (the report's axes, so the report's arm needs no extra turn).
_SHAPE_AXIS = {"H": np.array([0.0, 0.0, 1.0]), "P": np.array([0.0, 1.0, 0.0])}


def check_address(host: str, port: int) -> int:
    """The port to serve on: ``port`` itself, or where it is busy the next free one (0:
    any free port; `Viewer.url` says which); a ValueError unless a server can listen on
    ``host`` and some port from ``port`` to 65535 is free. (viser would retry a busy
    port on the next one itself, past 65535 into a traceback in its thread.)"""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"port must be 0…65535, got {port!r}")
    for p in [0] if port == 0 else range(port, 65536):
        try:
            with socket.create_server((host, p)):
                return p
        except OverflowError as exc:
            raise ValueError(f"cannot serve on host {host!r}: {exc}") from None
        except OSError as exc:
            if p == 0 or exc.errno != errno.EADDRINUSE:
                raise ValueError(f"cannot serve on host {host!r}: {exc.strerror or exc}") from None
    raise ValueError(f"no free port on {host!r} from {port} to 65535")


class _JointControls:
    """The GUI inputs of one joint."""

    def __init__(self, gui, spec):
        self.type = gui.add_dropdown("type", JOINT_LABELS, initial_value=_label(spec.type))
        self.limited = gui.add_checkbox("limit on", spec.limited)
        self.lower = gui.add_number("lower", spec.lower, step=0.01)
        self.upper = gui.add_number("upper", spec.upper, step=0.01)
        self.ball_kind = gui.add_dropdown("ball limit", BALL_KINDS, initial_value=spec.ball_kind)
        self.ball_limit = gui.add_number("ball limit (°)", spec.ball_limit, step=1.0)
        self.swing_limit = gui.add_number("swing cone (°)", spec.swing_limit, step=1.0)
        self.twist_lower = gui.add_number("twist lower (°)", spec.twist_lower, step=1.0)
        self.twist_upper = gui.add_number("twist upper (°)", spec.twist_upper, step=1.0)
        self.length = gui.add_number("link length", spec.length, min=0.01, step=0.05)
        self.show(spec)

    FIELDS = (
        "type",
        "limited",
        "lower",
        "upper",
        "ball_kind",
        "ball_limit",
        "swing_limit",
        "twist_lower",
        "twist_upper",
        "length",
    )

    def show(self, spec) -> None:
        """Show the inputs that apply to the joint's type, with its values."""
        self.type.value = _label(spec.type)
        self.limited.value = spec.limited
        for field in self.FIELDS[2:]:
            getattr(self, field).value = getattr(spec, field)
        box = spec.type != "B"
        swing_twist = not box and spec.ball_kind == "swing-twist"
        self.lower.visible = self.upper.visible = box
        self.ball_kind.visible = not box
        self.ball_limit.visible = not box and not swing_twist
        self.swing_limit.visible = self.twist_lower.visible = swing_twist
        self.twist_upper.visible = swing_twist


JOINT_LABELS = ("H — hinge (°)", "P — prismatic", "B — ball")


def _has_cone(spec) -> bool:
    return spec.type == "B" and spec.limited and spec.ball_kind == "swing-twist"


def _cone_mesh(half_angle: float, size: float, sides: int = 32):
    """A cone of ``half_angle`` about +y (a link's rest direction), apex at the origin,
    its rim on the sphere of radius ``size`` (so a cone wider than 90° opens backwards)."""
    phi = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    rim = size * np.stack(
        [
            math.sin(half_angle) * np.cos(phi),
            np.full(sides, math.cos(half_angle)),
            math.sin(half_angle) * np.sin(phi),
        ],
        axis=1,
    )
    vertices = np.concatenate([np.zeros((1, 3)), rim]).astype(np.float32)
    faces = np.stack([np.zeros(sides), 1 + np.arange(sides), 1 + (np.arange(sides) + 1) % sides])
    return vertices, faces.T.astype(np.uint32)


def _label(joint_type: str) -> str:
    return next(x for x in JOINT_LABELS if x.startswith(joint_type))


class Viewer:
    """A viser server showing ``session``: ``Viewer(Session("BHH"), port=8080)``.

    ``url`` is the address to open; `set_target` moves the targets from Python (as a
    drag would); `close` stops the loop and the server. The GUI's buttons call the
    methods of the same names (`store_start`, `store_end`, `play`, `reset`).
    ``up_axis`` is the world's vertical ("+y" or "+z"; default: "+y" for the report's
    arm, "+z" for a fixed model, as in a URDF; `jaxik view --bvh` passes `tallest_axis`).
    """

    def __init__(
        self,
        session: Session,
        host: str = "127.0.0.1",
        port: int = 8080,
        *,
        rate: float = 30.0,
        up_axis: str | None = None,
        log: Callable[[str], Any] | None = None,
    ):
        viser = _import_viser()
        port = check_address(host, port)
        if not rate > 0:
            raise ValueError(f"rate must be > 0 frames per second, got {rate!r}")
        if up_axis is None:
            up_axis = "+y" if session.editable else "+z"
        if up_axis not in UP_AXES:
            raise ValueError(f"up_axis must be one of {UP_AXES}, got {up_axis!r}")
        self.up_axis = up_axis
        self.session = session
        self._log = log or (lambda text: print(text, file=sys.stderr))
        self._lock = threading.RLock()
        self._syncing = False
        self._playing = False
        self._frame = 0
        self.last_error: str | None = None
        #: Who may load and drive the viewer (`gate`): its own pages only.
        self.gate = Gate(host, lambda: self.server.get_port())
        with guarding(self.gate):
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self._build_scene()
        self._build_gui()
        self.redraw()
        self._period = 1.0 / rate
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="jaxik-view", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        host = self.server.get_host()
        host = "127.0.0.1" if host in ("0.0.0.0", "") else host
        host = f"[{host}]" if ":" in host else host
        token = "" if self.gate.token is None else f"/?token={self.gate.token}"
        return f"http://{host}:{self.server.get_port()}{token}"

    # -- scene -----------------------------------------------------------------------
    def _build_scene(self) -> None:
        scene, s = self.server.scene, self.session
        if s.specs is not None:  # the report's arm
            reach = sum(x.length + max(x.upper, 0.0) * (x.type == "P") for x in s.specs)
            self._size, low, centre = 1.0, 0.0, np.zeros(3)
        else:  # a fixed model: shapes scaled to its size (the report's arm reaches 3)
            reach, centre, low = _extent(s, self.up_axis)
            self._size = reach / 3.0 if s.effector_names is None else reach / 5.0
        up = _UP[self.up_axis]
        scene.set_up_direction(self.up_axis)
        cell = 0.25 if s.specs is not None else 10.0 ** math.floor(math.log10(reach / 4.0))
        grid = "xz" if self.up_axis == "+y" else "xy"
        scene.add_grid("/grid", width=2 * reach, height=2 * reach, plane=grid, cell_size=cell,
                       position=tuple(low * up))  # fmt: skip
        side, depth = np.eye(3)[0], _UP["+z" if self.up_axis == "+y" else "+y"]
        if s.specs is not None:  # the camera: in front of the model, a little above
            view = 0.5 * side + 0.8 * up + 1.3 * depth
        elif s.effector_names is None:
            view = 1.3 * side + 0.6 * depth + 0.8 * up
        else:  # a skeleton: a whole body in view
            view = 0.9 * side + 0.4 * up + 1.6 * depth
        self.server.initial_camera.position = tuple(centre + reach * view)
        self.server.initial_camera.look_at = tuple(
            centre + 0.35 * reach * up * (s.specs is not None)
        )
        size = self._size
        self._links = scene.add_line_segments(
            "/model/links", self._segments(), colors=(70, 70, 80), thickness=0.06 * size
        )
        self._joints: list[Any] = []
        self._cones: dict[int, tuple[Any, Any]] = {}  # joint: (mesh, the swing it shows)
        self._joint_code = ""
        self.keys: dict[str, Any] = {}  # ghost line segments of the stored keys
        self._key_shown: dict[str, Any] = {}
        ends = s.positions[len(s.rotations) :]
        names = s.effector_names or ("tip",)
        pose = s.pose
        #: Per effector: its sphere, its error label, and its target's drag gizmo (None
        #: for a free effector: a target would move nothing).
        self._effectors: list[Any] = []
        self._labels: list[Any] = []
        self._targets: list[Any] = []
        rotations = self._rows(s.goal_rotation) if pose else None
        axes = dict(axes_length=0.3 * size, axes_radius=0.012 * size, origin_radius=0.0)
        for e, name in enumerate(names):
            node = f"/model/effector/{name}"
            self._effectors.append(
                scene.add_icosphere(node, radius=0.07 * size, color=(30, 30, 30), position=ends[e])
            )
            self._labels.append(
                scene.add_label(f"{node}/error", "", position=(0.08 * size, 0.08 * size, 0.0))
            )
            if pose:  # the target's axes and the effector's coincide when the pose is reached
                scene.add_frame(f"{node}/axes", **axes)
            if e not in s.driven:
                self._targets.append(None)
                continue
            target = scene.add_transform_controls(
                f"/target/{name}",
                scale=0.35 * size,
                disable_rotations=not pose,
                position=self._rows(s.goal)[e],
                wxyz=(1.0, 0.0, 0.0, 0.0) if rotations is None else _wxyz(rotations[e]),
            )
            scene.add_icosphere(f"/target/{name}/ball", radius=0.09 * size, color=(220, 30, 40))
            if pose:
                scene.add_frame(f"/target/{name}/axes", **axes)
            target.on_update(lambda _, e=e: self._guarded(lambda: self._on_drag(e)))
            self._targets.append(target)

    def _rows(self, x) -> np.ndarray:
        """A session's per-effector value with the effector axis (an arm's one row too)."""
        x = np.asarray(x)
        return x[None] if self.session.effector_names is None else x

    def _segments(self, positions: np.ndarray | None = None) -> np.ndarray:
        p = (self.session.positions if positions is None else positions).astype(np.float32)
        bones = np.asarray(self.session.bones)
        return np.stack([p[bones[:, 0]], p[bones[:, 1]]], axis=1)

    def _draw_keys(self) -> None:
        """Thin ghosts of the stored start and end poses (while they fit the arm)."""
        s = self.session
        for name, key in (("start", s.start), ("end", s.end)):
            node = self.keys.get(name)
            shown = key is not None and key.specs == s.specs
            if shown and self._key_shown.get(name) is not key:
                assert key is not None
                if node is not None:
                    node.remove()
                self.keys[name] = self.server.scene.add_line_segments(
                    f"/keys/{name}",
                    self._segments(key.positions),
                    KEY_COLORS[name],
                    thickness=0.025 * self._size,
                )
                self._key_shown[name] = key
            elif not shown and node is not None:
                node.remove()
                del self.keys[name]
                self._key_shown.pop(name, None)

    def _draw_joints(self) -> None:
        s = self.session
        if s.code != self._joint_code:  # a type changed: new shapes
            for node in self._joints:
                node.remove()
            self._joints = []
            size = self._size
            for i, t in enumerate(s.code):
                name, color = f"/arm/joint{i}", COLORS[t]
                if t == "H":  # a disc about the hinge axis
                    node = self.server.scene.add_cylinder(name, 0.13 * size, 0.12 * size, color)
                elif t == "P":  # a slider block along its axis
                    box = (0.16 * size, 0.26 * size, 0.16 * size)
                    node = self.server.scene.add_box(name, color, box)
                else:
                    node = self.server.scene.add_icosphere(name, 0.13 * size, color)
                self._joints.append(node)
            self._joint_code = s.code
        axes = np.asarray(s.model.axes, np.float64)
        for i, node in enumerate(self._joints):  # a joint's shape turns with it
            turn = np.eye(3)
            if s.code[i] in _SHAPE_AXIS:  # the shape's axis onto the joint's (local) axis
                turn = _align(_SHAPE_AXIS[s.code[i]], axes[i] / np.linalg.norm(axes[i]))
            node.position = s.positions[i]
            node.wxyz = _wxyz(s.rotations[i] @ turn)
        self._draw_cones()

    def _draw_cones(self) -> None:
        """A ball joint's swing cone, fixed in its parent's frame (the link's direction
        stays inside it)."""
        s = self.session
        for i, spec in enumerate(s.specs or ()):
            shape = (spec.swing_limit,) if _has_cone(spec) else None
            node, shown = self._cones.get(i, (None, None))
            if shape != shown:
                if node is not None:
                    node.remove()
                node = None
                if shape is not None:
                    vertices, faces = _cone_mesh(math.radians(spec.swing_limit), 0.45)
                    node = self.server.scene.add_mesh_simple(
                        f"/cones/joint{i}",
                        vertices,
                        faces,
                        color=COLORS["B"],
                        opacity=0.3,
                        side="double",
                        cast_shadow=False,
                        receive_shadow=False,
                    )
                self._cones[i] = (node, shape)
            if node is not None:
                node.position = s.positions[i]
                node.wxyz = _wxyz(s.rotations[i - 1] if i > 0 else np.eye(3))
        for i in [i for i in self._cones if i >= len(s.specs or ())]:
            node, _ = self._cones.pop(i)
            if node is not None:
                node.remove()

    def redraw(self) -> None:
        """Draw the session's state: the model, its effectors, the targets, the errors
        and the status."""
        s = self.session
        self._links.points = self._segments()
        self._draw_joints()
        self._draw_keys()
        goals, ends = self._rows(s.goal), self._rows(s.effector)
        errors = s.errors
        angles = s.orientation_errors
        for e, (node, label, target) in enumerate(
            zip(self._effectors, self._labels, self._targets, strict=True)
        ):
            node.position = ends[e]
            text = f"{errors[e]:.2e}"
            if angles is not None:
                node.wxyz = _wxyz(self._rows(s.effector_rotation)[e])
                text += f" · {math.degrees(angles[e]):.2g}°"
            label.text = "" if target is None else text
            if target is None:
                continue
            if not np.allclose(target.position, goals[e]):
                with self._quiet():
                    target.position = goals[e]
            if angles is not None:
                R = self._rows(s.goal_rotation)[e]
                if not np.allclose(_matrix(target.wxyz), R, atol=1e-9):
                    with self._quiet():
                        target.wxyz = _wxyz(R)
        error = f"error {s.error:.2e}"
        if angles is not None:
            error += f" · {math.degrees(s.orientation_error or 0.0):.2g}°"
        what = (
            s.code if s.effector_names is None else f"{s.code} ({len(s.effector_names)} effectors)"
        )
        status = f"**{what}** · {s.solver_name} · {error} · {s.last_steps} step(s) last frame"
        if self.last_error is not None:
            status = f"**⚠ {self.last_error}**\n\n{status}"
        self._status.content = status

    # -- GUI -------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui, s = self.server.gui, self.session
        legend = " · ".join(
            f"<span style='color:rgb{COLORS[t]}'>●</span> {_NAMES[t]}" for t in CODE
        )
        drag = "drag the red target" + ("s" if len(s.driven) > 1 else "")
        drag += " (the rings turn them)" if s.pose else ""
        gui.add_markdown(f"**jaxik** — {drag}.  \n{legend}")
        self._status = gui.add_markdown("")
        self.joint_controls: list[_JointControls] = []
        if s.specs is None:
            gui.add_markdown(
                f"{s.model.n_joints} joints from the model's file (not editable here)."
            )
        for i, spec in enumerate(s.specs or ()):
            with gui.add_folder(f"Joint {i + 1}", expand_by_default=i == 0):
                controls = _JointControls(gui, spec)
            for field in _JointControls.FIELDS:
                getattr(controls, field).on_update(
                    lambda _, i=i: self._guarded(lambda: self._on_joint(i))
                )
            self.joint_controls.append(controls)
        with gui.add_folder("Solver"):
            offered = live_solvers(s.pose, s.model)
            self.solver = gui.add_dropdown("solver", offered, initial_value=s.solver_name)
            self.alpha = gui.add_number("α (jt)", s.alpha, min=1e-6, step=0.01)
            self.damping = gui.add_number("λ (dls)", s.damping, min=1e-6, step=0.01)
            self.max_steps = gui.add_slider("max steps / frame", 1, 100, 1, min(s.max_steps, 100))
            self.tol = gui.add_number("tolerance", s.tol, min=1e-12, step=1e-6)
            self.live = gui.add_checkbox("solve continually", True)
        for handle in (self.solver, self.alpha, self.damping, self.max_steps, self.tol):
            handle.on_update(lambda _: self._guarded(self._on_solver))
        with gui.add_folder("Keys and replay"):
            buttons = {
                "store start": self.store_start,
                "store end": self.store_end,
                "play": self.play,
                "reset": self.reset,
            }
            self.mode = gui.add_dropdown("space", ("joint", "task"), initial_value="joint")
            self.frames = gui.add_number("frames", s.frames, min=2, max=10_000, step=1)
            self.buttons = {}
            for label, action in buttons.items():
                button = gui.add_button(label)
                button.on_click(lambda _, action=action: action())
                self.buttons[label] = button
            self.slider = gui.add_slider("frame", 0, s.frames - 1, 1, 0)
        self.slider.on_update(lambda _: self._guarded(self._on_slider))
        self.frames.on_update(lambda _: self._guarded(self._on_frames))

    @contextlib.contextmanager
    def _quiet(self):
        """Set GUI values without running their callbacks (viser runs them on set)."""
        old, self._syncing = self._syncing, True
        try:
            yield
        finally:
            self._syncing = old

    def _guarded(self, fn: Callable[[], Any], *, user: bool = True) -> None:
        """Run fn under the lock; show an exception instead of raising it. A user action
        that succeeds clears the shown error; the loop's ticks (user=False) do not, and
        redraw only when fn returns something other than False."""
        with self._lock:
            # Inside the lock: only this thread can be syncing (a GUI value set by the
            # viewer itself runs its callback at once, in this thread); another thread's
            # callback waits for the lock instead of being dropped.
            if self._syncing:
                return
            try:
                changed = fn()
                if user:
                    self.last_error = None
            except Exception as exc:  # shown, never raised into viser
                message = f"{type(exc).__name__}: {exc}".splitlines()[0]
                if message != self.last_error:
                    self._log(f"jaxik view: {message}")
                self.last_error, changed = message, True
            if changed is False:
                return
            try:
                self.redraw()
            except Exception as exc:
                self._log(f"jaxik view: redraw failed: {exc}")

    def _on_drag(self, e: int = 0) -> None:
        """Effector e's target was dragged (or turned)."""
        self._playing = False
        s, target = self.session, self._targets[e]
        goal: Any = np.asarray(target.position, np.float64)
        rotation: Any = _matrix(target.wxyz) if s.pose else None
        if s.effector_names is not None:
            name = s.effector_names[e]
            goal, rotation = {name: goal}, None if rotation is None else {name: rotation}
        s.move_target(goal, rotation)

    def _on_joint(self, i: int) -> None:
        c, specs = self.joint_controls[i], self.session.specs
        assert specs is not None  # joint controls exist for the editable arm only
        self._playing = False
        joint_type = c.type.value[0]
        if joint_type != specs[i].type:  # the limits shown are the old type's
            self.session.set_joint(i, type=joint_type, length=c.length.value)
        else:
            self.session.set_joint(
                i, limited=c.limited.value, **{f: getattr(c, f).value for f in c.FIELDS[2:]}
            )
        # Show the joint as the session now holds it (a new type: its default limits).
        # A rejected edit keeps what was typed, so a second edit can make it valid.
        specs = self.session.specs
        assert specs is not None
        with self._quiet():
            c.show(specs[i])

    def _on_solver(self) -> None:
        self.session.set_solver(
            self.solver.value,
            alpha=self.alpha.value,
            damping=self.damping.value,
            max_steps=int(self.max_steps.value),
            tol=self.tol.value,
        )

    def _on_frames(self) -> None:
        frames = self.frames.value  # a GUI number may arrive as a float
        if isinstance(frames, float) and frames.is_integer():
            frames = int(frames)
        self.session.frames = checks.integer("replay frames", frames, least=2, most=10_000)

    def _on_slider(self) -> None:
        self._playing = False
        if self.session.motion is not None:
            self.session.show(min(int(self.slider.value), self.session.motion.q.shape[0] - 1))

    # -- actions (the GUI's buttons) ---------------------------------------------------
    def set_target(self, goal, rotation=None) -> None:
        """Move the target to ``goal`` (and, for a pose target, turn it to ``rotation``)
        and solve a frame, as a drag in the page would: an arm's (3,) and (3, 3), a
        skeleton's per effector or a dict of effector names (`Session.move_target`)."""
        self._guarded(lambda: self._set_target(goal, rotation))

    def _set_target(self, goal, rotation) -> None:
        self._playing = False
        self.session.move_target(goal, rotation)

    def store_start(self) -> None:
        self._guarded(self.session.store_start)

    def store_end(self) -> None:
        self._guarded(self.session.store_end)

    def play(self) -> None:
        """Compute the replay from the start key to the end key and play it."""
        self._guarded(self._play)

    def _play(self) -> None:
        motion = self.session.replay(self.mode.value)
        with self._quiet():
            self.slider.max = motion.q.shape[0] - 1
            self.slider.value = 0
        self._frame, self._playing = 0, True

    def reset(self) -> None:
        def _reset():
            self._playing = False
            self.session.reset()

        self._guarded(_reset)

    # -- the loop ----------------------------------------------------------------------
    def _loop(self) -> None:
        while not self._stop.wait(self._period):
            self._guarded(self._tick, user=False)

    def _tick(self) -> bool:
        """One frame of the loop: the next replay frame, else a solver frame while the
        arm still moves. False when nothing changed (no redraw)."""
        s = self.session
        if self._playing and s.motion is not None:
            self._frame += 1
            if self._frame >= s.motion.q.shape[0]:
                self._playing = False
                return False
            s.show(self._frame)
            with self._quiet():
                self.slider.value = self._frame
            return True
        return bool(self.live.value) and s.step()

    def wait_still(self, timeout: float = 30.0) -> bool:
        """Wait until the loop has stopped moving the arm (the target reached, or the
        solver stalled); False after ``timeout`` seconds."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self._lock:
                if not (self.session.moving and self.live.value) and not self._playing:
                    return True
            time.sleep(2 * self._period)
        return False

    def close(self) -> None:
        """Stop the solving loop and the server."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.server.stop()


def serve(session: Session, host: str, port: int, up_axis: str | None = None) -> None:
    """Run the viewer until Ctrl-C (the CLI's `jaxik view`)."""
    t0 = time.perf_counter()
    if not is_loopback(host):
        print(
            f"jaxik: warning: serving on {host}, which other machines can reach; the URL "
            "below carries the access token every request needs",
            file=sys.stderr,
            flush=True,
        )
    viewer = Viewer(session, host, port, up_axis=up_axis)
    viewer.set_target(session.goal)  # compile the first frame before anyone drags
    busy = f" (port {port} was busy)" if port and viewer.server.get_port() != port else ""
    names = session.effector_names
    what = f"arm {session.code}" if names is None else f"skeleton, effectors {', '.join(names)}"
    print(
        f"jaxik viewer: {viewer.url}{busy}  ({what}, solver "
        f"{session.solver_name}, ready in {time.perf_counter() - t0:.1f} s; Ctrl-C stops)",
        flush=True,
    )
    try:
        while True:
            time.sleep(1.0)
    finally:
        viewer.close()
