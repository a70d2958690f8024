"""`jaxik view`: the report's interactive arm in a web browser, drawn with viser.

The viewer owns no IK logic: it draws a `Session` (`session.py`) and forwards the
user's edits to it. The target is a drag gizmo (with rotation rings for a pose target,
its orientation drawn as a frame beside the tip's); each move solves one frame from the
current pose, and a background loop keeps solving (30 frames a second) while the arm is
still moving, so a Jacobian-transpose arm closes its gap once the target stops.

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

    ``url`` is the address to open; `set_target` moves the target from Python (as a
    drag would); `close` stops the loop and the server. The GUI's buttons call the
    methods of the same names (`store_start`, `store_end`, `play`, `reset`).
    """

    def __init__(
        self,
        session: Session,
        host: str = "127.0.0.1",
        port: int = 8080,
        *,
        rate: float = 30.0,
        log: Callable[[str], Any] | None = None,
    ):
        viser = _import_viser()
        port = check_address(host, port)
        if not rate > 0:
            raise ValueError(f"rate must be > 0 frames per second, got {rate!r}")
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
        if s.specs is not None:  # the report's arm, y up
            reach = sum(x.length + max(x.upper, 0.0) * (x.type == "P") for x in s.specs)
            self._size = 1.0
            scene.set_up_direction("+y")
            scene.add_grid("/grid", width=2 * reach, height=2 * reach, plane="xz", cell_size=0.25)
            self.server.initial_camera.position = (0.5 * reach, 0.8 * reach, 1.3 * reach)
            self.server.initial_camera.look_at = (0.0, 0.35 * reach, 0.0)
        else:  # a URDF arm: z up (REP 103); shapes scaled to its reach (the report's is 3)
            reach = s.arm.reach()
            self._size = reach / 3.0
            scene.set_up_direction("+z")
            cell = 10.0 ** math.floor(math.log10(reach / 4.0))
            scene.add_grid("/grid", width=2 * reach, height=2 * reach, plane="xy", cell_size=cell)
            self.server.initial_camera.position = (1.3 * reach, 0.6 * reach, 0.8 * reach)
            self.server.initial_camera.look_at = (0.0, 0.0, 0.35 * reach)
        size = self._size
        self._links = scene.add_line_segments(
            "/arm/links", self._segments(), colors=(70, 70, 80), thickness=0.06
        )
        self._joints: list[Any] = []
        self._cones: dict[int, tuple[Any, Any]] = {}  # joint: (mesh, the swing it shows)
        self._joint_code = ""
        self.keys: dict[str, Any] = {}  # ghost line segments of the stored keys
        self._key_shown: dict[str, Any] = {}
        self._effector = scene.add_icosphere(
            "/arm/effector", radius=0.07 * size, color=(30, 30, 30), position=s.effector
        )
        self._label = scene.add_label(
            "/arm/effector/error", "", position=(0.08 * size, 0.08 * size, 0.0)
        )
        pose = s.goal_rotation is not None
        self._target = scene.add_transform_controls(
            "/target",
            scale=0.35 * size,
            disable_rotations=not pose,
            position=s.goal,
            wxyz=(1.0, 0.0, 0.0, 0.0) if s.goal_rotation is None else _wxyz(s.goal_rotation),
        )
        scene.add_icosphere("/target/ball", radius=0.09 * size, color=(220, 30, 40))
        if pose:  # the target's axes and the tip's: they coincide when the pose is reached
            axes = dict(axes_length=0.3 * size, axes_radius=0.012 * size, origin_radius=0.0)
            scene.add_frame("/target/axes", **axes)
            scene.add_frame("/arm/effector/axes", **axes)
        self._target.on_update(lambda _: self._guarded(self._on_drag))

    def _segments(self, positions: np.ndarray | None = None) -> np.ndarray:
        p = (self.session.positions if positions is None else positions).astype(np.float32)
        return np.stack([p[:-1], p[1:]], axis=1)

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
                    thickness=0.025,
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
        axes = np.asarray(s.arm.axes, np.float64)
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
        """Draw the session's state: arm, effector, target, error and status."""
        s = self.session
        self._links.points = self._segments()
        self._draw_joints()
        self._draw_keys()
        self._effector.position = s.effector
        if not np.allclose(self._target.position, s.goal):
            with self._quiet():
                self._target.position = s.goal
        error = f"error {s.error:.2e}"
        if s.goal_rotation is not None:
            self._effector.wxyz = _wxyz(s.tip_rotation)
            if not np.allclose(_matrix(self._target.wxyz), s.goal_rotation, atol=1e-9):
                with self._quiet():
                    self._target.wxyz = _wxyz(s.goal_rotation)
            error += f" · {math.degrees(s.orientation_error or 0.0):.2g}°"
        self._label.text = error
        status = f"**{s.code}** · {s.solver_name} · {error} · {s.last_steps} step(s) last frame"
        if self.last_error is not None:
            status = f"**⚠ {self.last_error}**\n\n{status}"
        self._status.content = status

    # -- GUI -------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui, s = self.server.gui, self.session
        legend = " · ".join(
            f"<span style='color:rgb{COLORS[t]}'>●</span> {_NAMES[t]}" for t in CODE
        )
        drag = "drag the red target (its rings turn it)" if s.pose else "drag the red target"
        gui.add_markdown(f"**jaxik** — {drag}.  \n{legend}")
        self._status = gui.add_markdown("")
        self.joint_controls: list[_JointControls] = []
        if s.specs is None:
            gui.add_markdown(f"{s.arm.n_joints} joints from the arm's file (not editable here).")
        for i, spec in enumerate(s.specs or ()):
            with gui.add_folder(f"Joint {i + 1}", expand_by_default=i == 0):
                controls = _JointControls(gui, spec)
            for field in _JointControls.FIELDS:
                getattr(controls, field).on_update(
                    lambda _, i=i: self._guarded(lambda: self._on_joint(i))
                )
            self.joint_controls.append(controls)
        with gui.add_folder("Solver"):
            offered = live_solvers(s.pose)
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

    def _on_drag(self) -> None:
        self._playing = False
        rotation = _matrix(self._target.wxyz) if self.session.pose else None
        self.session.move_target(np.asarray(self._target.position, np.float64), rotation)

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
        """Move the target to ``goal`` (and, for a pose target, turn it to ``rotation``,
        3×3) and solve a frame, as a drag in the page would."""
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


def serve(session: Session, host: str, port: int) -> None:
    """Run the viewer until Ctrl-C (the CLI's `jaxik view`)."""
    t0 = time.perf_counter()
    if not is_loopback(host):
        print(
            f"jaxik: warning: serving on {host}, which other machines can reach; the URL "
            "below carries the access token every request needs",
            file=sys.stderr,
            flush=True,
        )
    viewer = Viewer(session, host, port)
    viewer.set_target(session.goal)  # compile the first frame before anyone drags
    busy = f" (port {port} was busy)" if port and viewer.server.get_port() != port else ""
    print(
        f"jaxik viewer: {viewer.url}{busy}  (arm {session.code}, solver "
        f"{session.solver_name}, ready in {time.perf_counter() - t0:.1f} s; Ctrl-C stops)",
        flush=True,
    )
    try:
        while True:
            time.sleep(1.0)
    finally:
        viewer.close()
