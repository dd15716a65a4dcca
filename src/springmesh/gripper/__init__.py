"""A parallel-jaw gripper and the original demo's scripted grasp. Engine-free.

The gripper is two finger pads on a prismatic axis, driven by stroke (opening) and speed
like the originals' grippers; the hand moves kinematically in 6 DoF. ``spec`` holds the
presets, ``kinematics`` the pad poses, ``script`` the sequence and its run on any engine with
kinematic bodies, ``scenes`` the demo cloth.
"""

from springmesh.gripper.kinematics import Gripper
from springmesh.gripper.scenes import cloth_scene, corner_node
from springmesh.gripper.script import (
    GraspResult,
    GraspRun,
    Phase,
    grasp_sequence,
    hand_pose,
    start_grasp,
)
from springmesh.gripper.spec import GRIPPERS, PAD_COLOR, PALM_COLOR, PRESETS, GripperSpec, preset

__all__ = [
    "GRIPPERS",
    "PAD_COLOR",
    "PALM_COLOR",
    "PRESETS",
    "GraspResult",
    "GraspRun",
    "Gripper",
    "GripperSpec",
    "Phase",
    "cloth_scene",
    "corner_node",
    "grasp_sequence",
    "hand_pose",
    "preset",
    "start_grasp",
]
