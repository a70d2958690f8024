"""End to end: the viewer in a real headless browser (Debian's chromium, driven by
Playwright against that system browser, no browser download).

The test fails, never skips, when the browser is missing: `tests/install-browser.sh`
(run by the README's test command and by CI) installs it. Set ``JAXIK_SCREENSHOT`` to a
path to keep the screenshot (the README's figure is made this way).
"""

import io
import os
import shutil
import time

import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image

import jaxik as jk
from helpers import free_port, wait_for
from jaxik._viewer.server import COLORS, Viewer
from jaxik._viewer.session import Session

pytestmark = pytest.mark.xdist_group("viewer")

CHROMIUM = os.environ.get("JAXIK_CHROMIUM", "/usr/bin/chromium")
# As root, in a sandbox with no network: no sandbox, no GPU (SwiftShader draws WebGL),
# no background connections.
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-quic",
    "--no-first-run",
]
WIDTH, HEIGHT, PANEL = 1200, 760, 340  # the GUI panel covers the right PANEL pixels


def _scene(page) -> np.ndarray:
    """The 3D view: the screenshot left of the GUI panel, the axes widget (bottom left,
    red/green/blue like the joints) blanked."""
    png = page.screenshot()
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), np.int16)[:, : WIDTH - PANEL]
    img = img.copy()
    img[-100:, :100] = 255
    return img


def _pixels_near(img: np.ndarray, rgb, radius: float = 90.0) -> int:
    """Pixels within ``radius`` of a colour (lit surfaces are darker or lighter)."""
    return int((np.linalg.norm(img - np.asarray(rgb), axis=-1) < radius).sum())


def _ghost_pixels(img: np.ndarray) -> int:
    """Pixels of the start key's teal ghost (KEY_COLORS["start"], drawn unlit; the page's
    colour management lightens it to about (90, 200, 200)): low red, high green = blue."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(((r < 130) & (g > 150) & (b > 150) & (np.abs(g - b) < 40)).sum())


def _changed(a: np.ndarray, b: np.ndarray) -> float:
    return float((np.abs(a - b).max(axis=-1) > 40).mean())


def _settle(viewer: Viewer) -> None:
    assert viewer.wait_still(timeout=30)


def test_the_page_draws_the_arm_and_follows_the_server():
    assert shutil.which(CHROMIUM), (
        f"the browser test needs Debian's chromium at {CHROMIUM}: run tests/install-browser.sh "
        "(apt-get install -y chromium)"
    )
    from playwright.sync_api import sync_playwright

    arm = jk.Arm.from_code("BPH")
    q1 = arm.to_padded(jnp.asarray([-0.3, 0.0, -0.4, -0.2, -0.7]))
    q2 = arm.to_padded(jnp.asarray([0.2, 0.4, 0.6, 0.2, 0.9]))  # the README's pose
    viewer = Viewer(Session("BPH", solver="dls", max_steps=20), port=free_port())
    try:
        viewer.set_target(np.asarray(jk.end_effector(arm, q1)))
        _settle(viewer)
        viewer.store_start()  # drawn as a ghost: it stays where the arm was
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
            page.goto(viewer.url)
            page.get_by_text("Connected").wait_for(timeout=60_000)
            page.get_by_text("BPH · dls").wait_for(timeout=30_000)  # the GUI's status line
            # viser's "software rendering" notice (SwiftShader): hidden, its bar is orange
            page.add_style_tag(content=".mantine-Notifications-root{display:none !important}")

            # the scene rendered: every joint type's colour is on screen
            def drawn():
                img = _scene(page)
                return all(_pixels_near(img, COLORS[t]) > 50 for t in "BPH")

            assert wait_for(drawn, timeout=60, every=0.5), "the arm never appeared"
            time.sleep(1.0)
            before = _scene(page)
            time.sleep(1.0)
            still = _scene(page)
            assert _changed(before, still) < 1e-3  # the page is static while the arm is

            viewer.set_target(np.asarray(jk.end_effector(arm, q2)))
            _settle(viewer)
            assert viewer.session.error <= 1e-6
            assert wait_for(lambda: _changed(before, _scene(page)) > 5e-3, timeout=20, every=0.5)
            time.sleep(1.0)
            after = _scene(page)
            assert all(_pixels_near(after, COLORS[t]) > 50 for t in "BPH")
            page.get_by_text(f"error {viewer.session.error:.2e}").first.wait_for(timeout=10_000)
            # the start key's ghost: drawn (over the arm) when stored, and more of it in view
            # once the arm has left that pose
            assert 50 < _ghost_pixels(before) < _ghost_pixels(after)
            if os.environ.get("JAXIK_SCREENSHOT"):
                page.screenshot(path=os.environ["JAXIK_SCREENSHOT"])
            browser.close()
    finally:
        viewer.close()
