"""The links of a mesh: the force laws (``laws``, compiled, written once) and the link models
that combine them (``models``: one object per model, resolved from the material once).

See ``links.models`` for the models and ``links.laws`` for the laws; everything public of
both is here too.
"""

from springmesh.links.laws import (
    Terms,
    angular_drive,
    axial_damper,
    axial_damper_1,
    drive_1,
    linear_drive,
    range_spring,
    range_spring_1,
    soft_limit,
    soft_limit_1,
    soft_limit_acts,
    spring_acts_1,
    strain_1,
    strain_coefficients,
    strain_coefficients_1,
)
from springmesh.links.models import (
    ENDS,
    MODELS,
    AxialSpring,
    ConfigurableJoint,
    LinkModel,
    LinkTerms,
    RangeSpring,
    UnitySpring,
    anchor_error,
    box_inertia,
    cj_limit,
    cj_limit_coefficients,
    joint_frames,
    link_strain,
    link_vectors,
    model,
    model_of,
    node_inertia,
    register,
    sphere_inertia,
    spring_range,
    spring_terms,
    static_force,
    torn,
)

__all__ = [
    "ENDS", "MODELS", "AxialSpring", "ConfigurableJoint", "LinkModel", "LinkTerms",
    "RangeSpring", "Terms", "UnitySpring", "anchor_error", "angular_drive", "axial_damper",
    "axial_damper_1", "box_inertia", "cj_limit", "cj_limit_coefficients", "drive_1",
    "joint_frames", "linear_drive", "link_strain", "link_vectors", "model", "model_of",
    "node_inertia", "range_spring", "range_spring_1", "register", "soft_limit", "soft_limit_1",
    "soft_limit_acts", "spring_acts_1", "sphere_inertia", "spring_range", "spring_terms",
    "static_force", "strain_1", "strain_coefficients", "strain_coefficients_1", "torn",
]  # fmt: skip
