"""The bundled Panda: kinematics against Franka's DH table, names, servos, the --robot-mjcf loader."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from arm_agent import franka
from tests.helpers.mesh_panda import write_mesh_panda


@pytest.fixture(scope="module")
def panda():
    model = franka.franka_spec().compile()
    return model, mujoco.MjData(model)


def test_flange_matches_franka_dh_table_at_random_configurations(panda):
    model, data = panda
    hand = model.body(franka.HAND_BODY).id
    rz = np.array([[np.cos(-np.pi / 4), -np.sin(-np.pi / 4), 0], [np.sin(-np.pi / 4), np.cos(-np.pi / 4), 0], [0, 0, 1]])
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.uniform(franka.Q_LOWER, franka.Q_UPPER)
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        T = franka.dh_flange_pose(q)
        assert np.abs(data.xpos[hand] - T[:3, 3]).max() < 1e-9
        # The hand is the flange turned −45° about its z.
        assert np.abs(data.xmat[hand].reshape(3, 3) - T[:3, :3] @ rz).max() < 1e-9


def test_tcp_is_between_the_pads_along_the_approach_axis(panda):
    model, data = panda
    data.qpos[:7] = franka.HOME_Q
    mujoco.mj_kinematics(model, data)
    hand = model.body(franka.HAND_BODY).id
    R = data.xmat[hand].reshape(3, 3)
    offset = R.T @ (data.site(franka.TCP_SITE).xpos - data.xpos[hand])
    assert np.allclose(offset, [0, 0, franka.TCP_OFFSET_M], atol=1e-12)
    pads = [R.T @ (data.geom(g).xpos - data.xpos[hand]) for g in franka.PAD_GEOMS]
    assert np.allclose([p[2] for p in pads], franka.TCP_OFFSET_M, atol=1e-3)


def test_names_ranges_and_force_limits(panda):
    model, _ = panda
    for name, lo, hi in zip(franka.ARM_JOINTS, franka.Q_LOWER, franka.Q_UPPER):
        assert np.allclose(model.joint(name).range, [lo, hi])
    for name in franka.FINGER_JOINTS:
        assert np.allclose(model.joint(name).range, [0.0, 0.04])
    for name, tau in zip(franka.ARM_ACTUATORS, franka.TAU_MAX):
        assert np.allclose(model.actuator(name).forcerange, [-tau, tau])
    grip = model.actuator(franka.GRIPPER_ACTUATOR)
    assert np.allclose(grip.ctrlrange, [0.0, franka.GRIPPER_MAX_WIDTH_M])
    assert np.allclose(grip.forcerange, [-franka.GRIPPER_FORCE_N, franka.GRIPPER_FORCE_N])
    assert all(model.geom(g).condim == 4 for g in franka.PAD_GEOMS)


def test_servos_hold_and_track_a_pose_and_the_gripper_opens_to_its_width(panda):
    model, data = panda
    mujoco.mj_resetData(model, data)
    target = np.array([0.3, 0.4, -0.2, -1.8, 0.1, 2.0, 0.5])
    data.ctrl[:7] = target
    data.ctrl[7] = 0.05
    mujoco.mj_step(model, data, 1500)
    assert np.abs(data.qpos[:7] - target).max() < 2e-3
    assert data.qpos[7] + data.qpos[8] == pytest.approx(0.05, abs=1e-3)
    assert data.qpos[7] == pytest.approx(data.qpos[8], abs=1e-4)


def test_standalone_mjcf_compiles_with_the_same_structure():
    model = mujoco.MjModel.from_xml_string(franka.franka_mjcf())
    assert (model.nq, model.nu) == (9, 8)
    assert model.site(franka.TCP_SITE).id >= 0


def test_loader_accepts_a_model_with_the_same_names_and_adds_what_is_missing(tmp_path):
    # A stand-in for a mesh model: the bundled kinematics without actuators or TCP site.
    spec = franka.franka_spec()
    for element in list(spec.actuators) + list(spec.tendons) + list(spec.equalities):
        spec.delete(element)
    spec.delete(spec.site(franka.TCP_SITE))
    path = tmp_path / "panda_mesh.xml"
    path.write_text(spec.to_xml())
    model = franka.load_robot_spec(path).compile()
    assert [model.actuator(i).name for i in range(model.nu)] == [*franka.ARM_ACTUATORS, franka.GRIPPER_ACTUATOR]
    assert model.site(franka.TCP_SITE).id >= 0


def test_loader_lists_the_missing_names(tmp_path):
    path = tmp_path / "other_arm.xml"
    path.write_text('<mujoco><worldbody><body name="base"><joint name="joint1"/><geom size="0.1"/>'
                    '</body></worldbody></mujoco>')
    with pytest.raises(franka.RobotModelError) as err:
        franka.load_robot_spec(path)
    message = str(err.value)
    assert "joint2" in message and "finger_joint2" in message and "'hand'" in message
    assert message.split("lacks ")[1].startswith("joint2,")  # joint1 is there


def test_loader_reports_an_unreadable_file(tmp_path):
    with pytest.raises(franka.RobotModelError, match="cannot load"):
        franka.load_robot_spec(tmp_path / "missing.xml")


def test_loader_carries_mesh_files_as_assets(tmp_path):
    # The bundled model with its hand drawn by a mesh in a sub-folder, as Menagerie lays out its files.
    loaded = franka.load_robot_spec(write_mesh_panda(tmp_path))
    model = loaded.compile()
    assert model.nmesh == 1
    assert list(loaded.assets) == ["robot_mesh0_hand.obj"]
    assert [model.actuator(i).name for i in range(model.nu)] == [*franka.ARM_ACTUATORS, franka.GRIPPER_ACTUATOR]
    # The export compiles from memory alone: no file is needed beside it.
    remote = mujoco.MjModel.from_xml_string(loaded.to_xml(), dict(loaded.assets))
    assert remote.nmesh == 1
