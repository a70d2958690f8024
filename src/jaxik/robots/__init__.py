"""Robot files shipped with jaxik (kinematics only)."""

from pathlib import Path

#: The Franka Emika Panda's URDF (from pybullet_data, Apache-2.0: ``LICENSE.txt`` here);
#: ``jaxik.Arm.from_urdf(jaxik.PANDA_URDF, tip="panda_hand")`` is its 7-joint arm.
PANDA_URDF = str(Path(__file__).with_name("panda.urdf"))

#: The KUKA LBR iiwa 14 R820's URDF (from pybullet_data, BSD 2-clause: the notice is in
#: the file); ``jaxik.Arm.from_urdf(jaxik.IIWA14_URDF, tip="lbr_iiwa_link_7")`` is its
#: 7-joint arm.
IIWA14_URDF = str(Path(__file__).with_name("iiwa14.urdf"))

#: jaxik's hard 3-hinge arm (axes z, y, y; 1 m links; ±π), the bench's ``zyy`` problem:
#: ``jaxik.Arm.from_urdf(jaxik.robots.ZYY_URDF, tip="tip")``.
ZYY_URDF = str(Path(__file__).with_name("zyy.urdf"))

#: A humanoid clip (BVH, 40 frames, made by ``experiments/humanoid_clip.py`` from
#: `humanoid`'s skeleton; jaxik's own): ``jaxik.Skeleton.from_bvh(jaxik.HUMANOID_BVH)``.
HUMANOID_BVH = str(Path(__file__).with_name("humanoid.bvh"))
