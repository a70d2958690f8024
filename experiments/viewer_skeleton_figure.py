"""docs/figures/viewer-skeleton.png: the shipped humanoid BVH in `jaxik view`, its five
targets moved to frame 25 of its clip (the NumPy FK of that frame's pose), reached by
`lm` from the rest pose, shot in headless Chromium as tests/test_viewer_e2e.py does.
Prints each effector's error. Run: python experiments/viewer_skeleton_figure.py [frame]"""

import pathlib
import sys
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import jaxik as jk  # noqa: E402
from helpers import free_port, numpy_tree  # noqa: E402
from jaxik._viewer.server import Viewer, tallest_axis  # noqa: E402
from jaxik._viewer.session import Session  # noqa: E402
from test_viewer_e2e import ARGS, CHROMIUM, HEIGHT, WIDTH  # noqa: E402

FRAME = int(sys.argv[1]) if len(sys.argv) > 1 else 25


def main() -> None:
    from playwright.sync_api import sync_playwright

    skeleton, clip = jk.Skeleton.from_bvh(jk.HUMANOID_BVH)
    session = Session(model=skeleton, solver="lm", max_steps=20)
    viewer = Viewer(session, port=free_port(), up_axis=tallest_axis(session))
    try:
        goals = numpy_tree(skeleton, np.asarray(skeleton.to_padded(clip.q[FRAME])))[0]
        viewer.set_target(dict(zip(skeleton.effector_names, goals, strict=True)))
        assert viewer.wait_still(timeout=60), "the skeleton never settled"
        reached = numpy_tree(skeleton, np.asarray(session.q))[0]
        for name, e in zip(skeleton.effector_names, np.linalg.norm(reached - goals, axis=1),
                           strict=True):  # fmt: skip
            print(f"{name}: {e:.2e} m")
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
            page.goto(viewer.url)
            page.get_by_text("Connected").wait_for(timeout=60_000)
            page.add_style_tag(content=".mantine-Notifications-root{display:none !important}")
            time.sleep(6.0)  # SwiftShader draws the scene
            page.screenshot(path=str(ROOT / "docs" / "figures" / "viewer-skeleton.png"))
            browser.close()
    finally:
        viewer.close()


if __name__ == "__main__":
    main()
