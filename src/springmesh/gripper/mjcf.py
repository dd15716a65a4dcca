"""A gripper's own model in an MJCF file beside the material (``springmesh export --gripper``).

The model is the one springmesh reads (gripper/models.py: its package's file, repaired to
load), made fit to be simulated beside a cloth by a user's own MuJoCo loop:

- its collision geoms meet the nodes and other objects, never each other (robosuite's 2F-85
  base sits 19 mm inside its own knuckles), with the material's contact (solref, solimp);
- tendon couplers between the finger joints become joint equalities (the 2F-85's fixed
  tendons let the linkage wander: a joint reached 4.7 rad), from the coupling springmesh
  uses for its kinematics;
- a model with no actuator (the SmartGripper's URDF) gets a position actuator on its driving
  joint, up to the data sheet's grip force;
- its root is a mocap body (a user moves it by ``data.mocap_pos`` / ``mocap_quat``, or welds
  it to a robot's flange).

The MuJoCo engine simulates the same text kinematically instead (KinematicModels).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from springmesh.errors import ParameterError
from springmesh.gripper.spec import GripperSpec
from springmesh.scene import Scene

PREFIX = "gripper/"  # the names of the gripper's elements in an exported file
ACTUATOR_KP = 1000.0  # [N/m or N m/rad] the position actuator added where a model has none


def gripper_spec(gripper: GripperSpec, options=None):
    """The gripper's model as a ``mujoco.MjSpec``, repaired for simulation (see the module),
    its contacts the material's under the mujoco engine's ``options``."""
    import mujoco

    from springmesh.engines.mujoco import mjcf

    a = _articulation(gripper)
    child = mujoco.MjSpec.from_string(a.text)
    mjcf.model_contacts(child, options)
    driver, c0 = next(iter(a.couplings.items()))
    uncoupled: set[str] = set()  # the joints whose coupler tendons are dropped
    for t in list(child.tendons):
        joints = {w.target.name for w in t.path if w.type == mujoco.mjtWrap.mjWRAP_JOINT}
        if joints and joints <= set(a.couplings):
            child.delete(t)
            uncoupled |= joints
    for joint in sorted(uncoupled - {driver}, key=list(a.couplings).index):
        child.add_equality(
            type=mujoco.mjtEq.mjEQ_JOINT, name1=joint, name2=driver,
            data=np.r_[0.0, a.couplings[joint] / c0, np.zeros(10)],  # joint = c / c0 driver
        )  # fmt: skip
    if not any(True for _ in child.actuators):
        j = child.joint(driver)
        child.add_actuator(
            name="drive", target=driver, trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=np.r_[ACTUATOR_KP, np.zeros(9)],
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            biasprm=np.r_[0.0, -ACTUATOR_KP, np.zeros(8)],
            ctrlrange=list(j.range), ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            forcerange=[-gripper.force_max, gripper.force_max],
            forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )  # fmt: skip
    return child


def _articulation(gripper: GripperSpec):
    if gripper.articulation is None:
        why = gripper.note or "a box preset"
        raise ParameterError("gripper", gripper.name, f"has no model to export ({why})")
    return gripper.articulation


def attach_gripper(
    spec,
    gripper: GripperSpec,
    position: Sequence[float],
    quaternion: Sequence[float],
    options=None,
    prefix: str = PREFIX,
):
    """Put ``gripper``'s model into ``spec`` (a ``mujoco.MjSpec``), every name prefixed,
    with its root, a mocap body, at ``position`` and ``quaternion`` (world, w x y z: e.g.
    ``Gripper.model_pose()``); returns ``spec``."""
    child = gripper_spec(gripper, options)
    root = child.worldbody.first_body()
    root.mocap = True
    root.pos, root.quat = list(position), list(quaternion)
    spec.attach(child, frame=spec.worldbody.add_frame(), prefix=prefix)
    return spec


def scene_with_gripper(scene: Scene, gripper: GripperSpec, options=None) -> str:
    """The scene's MJCF (``engines.mujoco.mjcf.scene_xml``) with ``gripper``'s model beside
    it, open, above the cloth's corner where the scripted grasp starts (its first phase's
    pose), and a keyframe ``grasp_start`` that holds the fingers open there. The text is
    MuJoCo's ``MjSpec.to_xml``: its numbers keep about 16 digits, so a site can move by
    1e-17 m against ``scene_xml``'s."""
    import mujoco

    from springmesh.engines.mujoco import mjcf
    from springmesh.gripper.kinematics import Gripper
    from springmesh.gripper.scenes import corner_node
    from springmesh.gripper.script import grasp_sequence

    _articulation(gripper)
    top = scene.topology
    target = top.positions[corner_node(scene)]
    # the first phase's pose (open, above the corner) does not depend on the closing width
    first = grasp_sequence(gripper, target, top.positions.mean(axis=0), gripper.stroke_min)[0]
    hand = Gripper(gripper, first.position, first.quaternion, gripper.stroke_max)
    position, quaternion, joints = hand.model_pose()
    spec = mujoco.MjSpec.from_string(mjcf.scene_xml(scene, options))
    attach_gripper(spec, gripper, position, quaternion, options)
    m = spec.compile()
    qpos, ctrl = m.qpos0.copy(), np.zeros(m.nu)
    for joint, value in joints.items():
        qpos[m.joint(PREFIX + joint).qposadr[0]] = value
    for i in range(m.nu):
        ctrl[i] = joints[m.joint(m.actuator_trnid[i, 0]).name.removeprefix(PREFIX)]
    spec.add_key(name="grasp_start", qpos=qpos, ctrl=ctrl, mpos=position, mquat=quaternion)
    return spec.to_xml()
