"""The viser viewer's wiring, without a browser: GUI edits reach the session, errors
are shown in the GUI and never stop the server, the loop plays replays."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxik as jk
from helpers import (
    URDF_SAMPLE,
    fork,
    free_port,
    key,
    numpy_frames,
    numpy_tip_pose,
    numpy_tree,
    wait_for,
)
from jaxik._so3 import exp
from jaxik._viewer.server import Viewer, _matrix, _wxyz
from jaxik._viewer.session import Session

pytestmark = pytest.mark.xdist_group("viewer")


@pytest.fixture
def viewer():
    logged: list[str] = []
    v = Viewer(Session("HHH", solver="dls", frames=8), port=free_port(), log=logged.append)
    v.logged = logged
    yield v
    v.close()


def test_wxyz_is_the_rotation():
    rng = np.random.default_rng(0)
    # random rotations, and angles near π where Shepperd's method switches branch
    rotvecs = list(rng.normal(size=(5, 3)) * 1.5) + [
        np.array([0.0, 3.1, 0.2]),
        np.array([3.14, 0, 0]),
    ]
    for w in rotvecs:
        R = np.asarray(exp(jnp.asarray(w)))
        q = _wxyz(R)
        # rotate a vector by the quaternion and by the matrix
        v = rng.normal(size=3)
        u, s = q[1:], q[0]
        rotated = 2 * np.dot(u, v) * u + (s * s - np.dot(u, u)) * v + 2 * s * np.cross(u, v)
        np.testing.assert_allclose(rotated, R @ v, atol=1e-12)
        np.testing.assert_allclose(_matrix(-2.0 * q), R, atol=1e-12)  # back, any scale or sign


def test_gui_edits_reach_the_session_and_errors_stay_in_the_gui(viewer):
    s = viewer.session
    controls = viewer.joint_controls[1]
    controls.type.value = "B — ball"  # as a click in the dropdown would
    assert s.code == "HBH" and viewer.last_error is None
    assert controls.ball_limit.visible and not controls.lower.visible
    controls.ball_kind.value = "swing-twist"  # cone and twist fields, and the cone drawn
    assert controls.swing_limit.visible and not controls.ball_limit.visible
    assert s.specs[1].ball_kind == "swing-twist" and viewer._cones[1][0] is not None
    controls.swing_limit.value = 45.0
    assert abs(float(s.model.swing_limit[1]) - np.radians(45.0)) < 1e-12
    controls.ball_kind.value = "angle"
    assert viewer._cones[1][0] is None and controls.ball_limit.visible
    controls.type.value = "P — prismatic"  # the new type's own limits, not the old ones
    assert s.specs[1].type == "P" and (s.specs[1].lower, s.specs[1].upper) == (-0.5, 0.5)
    assert (controls.lower.value, controls.upper.value) == (-0.5, 0.5)
    controls.type.value = "B — ball"
    controls = viewer.joint_controls[0]
    controls.lower.value = 100.0  # valid: below the upper limit 150
    controls.upper.value = 50.0  # now lower > upper: rejected, shown, server alive
    assert "lower limit 100.0 > upper limit 50.0" in viewer.last_error
    assert "⚠" in viewer._status.content
    assert s.specs[0].upper == 150.0 and controls.upper.value == 50.0  # kept as typed
    assert viewer._thread.is_alive()
    controls.upper.value = 120.0  # the second edit makes it valid: error cleared
    assert viewer.last_error is None and s.specs[0].upper == 120.0
    viewer.max_steps.value = 3
    viewer.damping.value = 0.2
    viewer.solver.value = "jt-buss"
    assert (s.solver_name, s.max_steps, s.damping) == ("jt-buss", 3, 0.2)
    viewer.alpha.value = -1.0
    assert "α (alpha) must be a positive" in viewer.last_error
    assert any("α (alpha)" in line for line in viewer.logged)


def test_target_drag_solves_and_the_loop_keeps_solving(viewer):
    s = viewer.session
    viewer.max_steps.value = 1  # one DLS step per frame: one frame cannot reach the goal
    arm = jk.Arm.from_code("HHH")
    goal = np.asarray(jk.end_effector(arm, jk.random_pose(key(7), arm)))
    with viewer._lock:  # hold the loop back to look at the first frame alone
        viewer.set_target(goal)
        assert s.last_steps == 1 and s.error > 1e-3
    np.testing.assert_allclose(viewer._targets[0].position, goal, atol=1e-6)
    assert viewer.wait_still(timeout=20)  # the loop went on solving, frame by frame
    assert s.error <= s.tol
    np.testing.assert_allclose(viewer._links.points[-1, 1], s.effector, atol=1e-6)


def test_a_failing_solver_is_shown_and_the_loop_survives(viewer, monkeypatch):
    s = viewer.session

    def broken():
        raise RuntimeError("the solver blew up")

    monkeypatch.setattr(s, "step", broken)
    assert wait_for(lambda: viewer.last_error is not None, timeout=5)
    assert "RuntimeError: the solver blew up" in viewer.last_error
    assert viewer._thread.is_alive()
    assert sum("blew up" in line for line in viewer.logged) == 1  # logged once, not per tick
    monkeypatch.undo()
    viewer.reset()
    assert viewer.last_error is None


def test_buttons_store_keys_and_play_the_replay(viewer):
    viewer.play()
    assert "store a start pose first" in viewer.last_error
    viewer.store_start()
    ghost = viewer.keys["start"].points  # the stored pose drawn as a ghost
    np.testing.assert_allclose(ghost[:, 0], viewer.session.start.positions[:-1], atol=1e-6)
    np.testing.assert_allclose(ghost[-1, 1], viewer.session.effector, atol=1e-6)
    viewer.set_target(viewer.session.goal + np.array([0.4, -0.3, 0.0]))
    assert viewer.wait_still(timeout=20)
    viewer.store_end()
    viewer.play()
    assert viewer.last_error is None
    assert viewer.slider.max == 7
    assert wait_for(lambda: not viewer._playing, timeout=20)
    assert viewer.slider.value == 7  # the loop stepped through every frame
    np.testing.assert_allclose(viewer.session.q, viewer.session.end.q, atol=1e-12)
    viewer.slider.value = 2  # scrubbing shows that frame
    np.testing.assert_allclose(viewer.session.q, viewer.session.motion.q[2])
    viewer.joint_controls[0].type.value = "P — prismatic"  # the keys no longer fit: no ghosts
    assert viewer.keys == {}


def test_a_urdf_arm_with_a_pose_target_turns_the_target_and_draws_the_joint_axes():
    arm = jk.Arm.from_urdf(URDF_SAMPLE, tip="tool")
    v = Viewer(Session(model=arm, pose=True, solver="dls", max_steps=20), port=free_port())
    try:
        s = v.session
        assert v.joint_controls == [] and "ccd" not in v.solver.options
        assert v.solver.options == ("lm", "jt", "jt-buss", "pinv", "dls", "sdls")
        # a target a drag away (a 4-joint arm reaches few poses): turned by the rings
        nudge = jnp.asarray([[0.2, 0, 0], [0.05, 0, 0], [-0.2, 0, 0], [0.1, 0, 0]])
        q = jk.project(arm, s.q + nudge)
        T = numpy_tip_pose(arm, q)
        v.set_target(T[:3, 3], T[:3, :3])
        np.testing.assert_allclose(_matrix(v._targets[0].wxyz), T[:3, :3], atol=1e-12)
        assert v.wait_still(timeout=30) and v.last_error is None
        assert s.error <= 1e-6 and s.orientation_error <= 2e-6
        reached = numpy_tip_pose(arm, s.q)  # the tip's axes are drawn at the tip's pose
        np.testing.assert_allclose(_matrix(v._effectors[0].wxyz), reached[:3, :3], atol=1e-9)
        assert "°" in v._labels[0].text
        # each joint's shape turns its own axis (a hinge's disc z, a slider's block y)
        # onto the joint's world axis, as the NumPy FK has it
        _, rotations = numpy_frames(arm, s.q)
        for i, (node, t) in enumerate(zip(v._joints, s.code, strict=True)):
            world = rotations[i + 1] @ np.asarray(arm.axes[i])
            shape_axis = np.array([0.0, 0.0, 1.0]) if t == "H" else np.array([0.0, 1.0, 0.0])
            np.testing.assert_allclose(_matrix(node.wxyz) @ shape_axis, world, atol=1e-9)
        # the rings turn the target: the client sends a new orientation, the arm follows
        turned = exp(jnp.asarray([0.0, 0.0, 0.15])) @ reached[:3, :3]
        v._targets[0].wxyz = _wxyz(np.asarray(turned))
        v._guarded(v._on_drag)
        np.testing.assert_allclose(s.goal_rotation, turned, atol=1e-12)
        assert v.wait_still(timeout=30) and v.last_error is None
    finally:
        v.close()


def test_a_skeleton_gets_a_target_per_driven_effector_and_its_bones_drawn():
    body = fork().replace(weights=[1.0, 0.0])  # the right effector free: no target
    v = Viewer(Session(model=body, solver="lm", max_steps=20), port=free_port())
    try:
        s = v.session
        assert v._targets[1] is None and v._targets[0] is not None
        assert len(v._effectors) == 2 and v.up_axis == "+z"
        # drag the left target (as the client would send it) to a pose a nudge away
        q = np.asarray(jk.project(body, s.q + 0.3))
        goal = numpy_tree(body, q)[0][0]
        v._targets[0].position = tuple(goal)
        v._guarded(lambda: v._on_drag(0))
        assert v.wait_still(timeout=60) and v.last_error is None
        ends, _ = numpy_tree(body, np.asarray(s.q))
        assert np.linalg.norm(ends[0] - goal) <= 1e-6 and s.errors[1] == 0.0
        np.testing.assert_allclose(v._effectors[0].position, ends[0], atol=1e-6)
        assert v._labels[1].text == "" and "2 effectors" in v._status.content
        # the bones: each joint's pivot to its parent's, each effector to its joint's
        # pivot, where the NumPy FK puts them (a pivot: the effector less its point,
        # turned by the joint's frame R_j = R_k·tipᵀ)
        _, rots = numpy_tree(body, np.asarray(s.q))
        frame = rots @ np.swapaxes(np.asarray(body.tips, np.float64), -1, -2)
        pivots = ends - np.einsum("kij,kj->ki", frame, np.asarray(body.points, np.float64))
        segments = np.asarray(v._links.points, np.float64)
        assert segments.shape == (6, 2, 3)
        np.testing.assert_allclose(segments[4:, 1], ends, atol=1e-5)  # float32 in viser
        np.testing.assert_allclose(segments[4:, 0], pivots, atol=1e-5)
    finally:
        v.close()


# -- the gate: only the viewer's own pages load it or drive it ------------------------
def _get(port: int, host_header: str, path: str = "/", cookie: str | None = None):
    import http.client

    c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    c.putrequest("GET", path, skip_host=True)
    c.putheader("Host", host_header)
    if cookie is not None:
        c.putheader("Cookie", cookie)
    c.endheaders()
    r = c.getresponse()
    r.read()
    c.close()
    return r.status, r.getheader("Set-Cookie")


def _websocket(port: int, origin: str):
    import viser
    import websockets.sync.client as client

    return client.connect(
        f"ws://127.0.0.1:{port}",
        origin=origin,
        subprotocols=[f"viser-v{viser.__version__}"],
        open_timeout=10,
    )


def test_a_foreign_origin_or_host_is_refused_and_moves_nothing(viewer):
    """A websocket from another site's page, and a request under a foreign (DNS-rebound)
    Host name, get 403 before viser sees them; the viewer's own origin gets through."""
    import websockets.exceptions

    port = viewer.server.get_port()
    assert _get(port, f"127.0.0.1:{port}")[0] == 200
    assert _get(port, f"localhost:{port}")[0] == 200
    assert _get(port, "evil.example")[0] == 403
    assert _get(port, f"evil.example:{port}")[0] == 403
    with _websocket(port, f"http://localhost:{port}"):
        pass
    goal = viewer.session.goal.copy()
    for origin in ("http://evil.example", f"http://evil.example:{port}", "null"):
        with pytest.raises(websockets.exceptions.InvalidStatus, match="403"):
            _websocket(port, origin)
    np.testing.assert_array_equal(viewer.session.goal, goal)


def test_off_loopback_every_request_needs_the_token():
    v = Viewer(Session("HHH"), host="0.0.0.0", port=free_port())
    try:
        port, token = v.server.get_port(), v.gate.token
        assert token and v.url.endswith(f"/?token={token}")
        here = f"127.0.0.1:{port}"
        assert _get(port, here)[0] == 403
        assert _get(port, here, "/?token=wrong")[0] == 403
        status, cookie = _get(port, here, f"/?token={token}")
        assert status == 200 and cookie.startswith(f"jaxik-token={token};")
        assert _get(port, here, cookie=cookie.split(";")[0])[0] == 200
        assert _get(port, here, cookie="jaxik-token=guess")[0] == 403
    finally:
        v.close()


def test_a_busy_port_moves_to_the_next_free_one_and_the_last_busy_port_is_one_line():
    import socket

    from jaxik._viewer.server import check_address

    with socket.create_server(("127.0.0.1", 0)) as taken:
        busy = taken.getsockname()[1]
        assert check_address("127.0.0.1", busy) > busy
    try:
        last = socket.create_server(("127.0.0.1", 65535))
    except OSError:
        pytest.skip("port 65535 is in use on this machine")
    with last, pytest.raises(ValueError, match="no free port on '127.0.0.1' from 65535"):
        check_address("127.0.0.1", 65535)
