"""`Skeleton.to_mjcf`: MuJoCo's FK of the written model (an independent implementation)
puts every effector site where jaxik's FK puts the effector, position and frame."""

import numpy as np
import pytest

import jaxik as jk
from helpers import humanoid

mujoco = pytest.importorskip("mujoco")


def test_mujocos_fk_of_the_written_model_is_jaxiks():
    from jaxik._mjcf import qpos_from_q

    sk = humanoid()
    model = mujoco.MjModel.from_xml_string(sk.to_mjcf())
    data = mujoco.MjData(model)
    assert model.nsite == 5 and model.njnt == sk.n_joints
    rng = np.random.default_rng(40)
    for _ in range(10):
        q = np.asarray(sk.to_padded(sk.to_flat(sk.default_pose()))) + rng.normal(0, 0.5, (20, 3))
        q = np.asarray(jk.project(sk, q))
        data.qpos[:] = qpos_from_q(sk, model, q)
        mujoco.mj_kinematics(model, data)
        poses = np.asarray(jk.effector_poses(sk, q))
        for k, name in enumerate(sk.effector_names):
            site = model.site(name).id
            np.testing.assert_allclose(data.site_xpos[site], poses[k, :3, 3], atol=1e-12)
            np.testing.assert_allclose(
                data.site_xmat[site].reshape(3, 3), poses[k, :3, :3], atol=1e-12
            )


def test_limits_that_mjcf_has_are_written_and_swing_twist_is_named():
    text = humanoid().to_mjcf()
    assert 'name="l_elbow" type="hinge" axis="0 1 0" limited="true" range="-2.5 0"' in text
    assert 'name="pelvis" type="ball" limited="true" range="0 0.6' in text
    assert "l_shoulder: its swing–twist limit has no MJCF form" in text
