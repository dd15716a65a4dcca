"""The paper's construction in UsdPhysics, for PhysX readers (Isaac Sim, Omniverse).

Nodes as rigid bodies with sphere colliders and mass, links as joints, the fixed nodes
static, the nodes' colliders filtered from each other; the surface mesh for display. UsdPhysics
has no cloth or deformable schema, so this is the one portable physical form; what it cannot
express is in the stage's documentation string and docs/usd.md.

UsdPhysics' distance joint has no spring: the spring is written in PhysX's own schema
attributes (``PhysxPhysicsDistanceJointAPI``: ``springEnabled``, ``springStiffness``,
``springDamping``), which Isaac Sim reads and other readers ignore. Writing is one prim a node
and a joint a link: the USD API forces a loop. Written with ``springmesh.io.usd``'s helpers,
atomically. No SAPIEN import: export works wherever usd-core is installed.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from springmesh import links
from springmesh.io.usd import _body, _mesh, _new_stage, _pxr, _save, _set_pose

PHYSICS_DOC = """springmesh: the paper's construction (Sellart et al. 2026) for PhysX readers.
Nodes are rigid bodies with sphere colliders and mass; links are joints; fixed nodes are static
colliders; the node colliders are filtered from each other (collision group NodeColliders).
Spring Joints: PhysicsDistanceJoint with PhysX's spring (PhysxPhysicsDistanceJointAPI) acting
outside [minDistance, maxDistance]. Configurable Joints: a D6 PhysicsJoint with linear and
angular drives (angular stiffness and damping per degree, as UsdPhysics counts angles) and a
linear limit of +-L on each axis whose softness is PhysX's (PhysxLimitAPI).
Not expressed: {missing}."""


def _missing(scene) -> list[str]:
    mat = scene.material
    out = ["the solver settings of springmesh's PhysX profiles (iterations, TGS or PGS)"]
    if mat.freeze_rotation:
        out.append("freeze_rotation (UsdPhysics has no axis lock: the nodes may turn)")
    if mat.strain_dependent:
        out.append("the strain-dependent stiffness and damping (written at their base values)")
    if mat.break_strain is not None:
        out.append("break_strain (only break_force is a joint attribute)")
    return out


def write_physics(scene, out: str | os.PathLike) -> Path:
    """``scene`` in the paper's construction as UsdPhysics (the module's docstring), with the
    surface mesh for display. Returns the path written."""
    Gf, Sdf, Usd, UsdGeom, UsdPhysics, UsdShade, Vt = _pxr()
    FLOAT = Sdf.ValueTypeNames.Float
    top, mat = scene.topology, scene.material
    stage = _new_stage(doc=PHYSICS_DOC.format(missing="; ".join(_missing(scene))))
    _mesh(stage, top, top.positions)
    physics = UsdPhysics.Scene.Define(stage, "/World/PhysicsScene")
    physics.CreateGravityDirectionAttr(Gf.Vec3f(0.0, 0.0, -1.0))
    physics.CreateGravityMagnitudeAttr(float(scene.gravity))

    looks = UsdShade.Material.Define(stage, "/World/NodeMaterial")
    pm = UsdPhysics.MaterialAPI.Apply(looks.GetPrim())
    pm.CreateStaticFrictionAttr(float(mat.friction))
    pm.CreateDynamicFrictionAttr(float(mat.friction))
    pm.CreateRestitutionAttr(float(mat.bounciness))

    group = UsdPhysics.CollisionGroup.Define(stage, "/World/NodeColliders")
    group.CreateFilteredGroupsRel().AddTarget(group.GetPath())  # nodes never meet each other
    members = group.GetCollidersCollectionAPI().CreateIncludesRel()

    r = mat.radius(top)
    fixed = scene.fixed
    collider = np.ones(top.n_nodes, bool) if mat.colliders == "all" else top.layer == 0
    inertia = links.node_inertia(mat, top)
    UsdGeom.Scope.Define(stage, "/World/Nodes")
    for i in range(top.n_nodes):  # one prim a node: the USD API's own loop
        node = UsdGeom.Xform.Define(stage, f"/World/Nodes/node_{i}")
        node.AddTranslateOp().Set(Gf.Vec3d(*map(float, top.positions[i])))
        prim = node.GetPrim()
        if not fixed[i]:
            UsdPhysics.RigidBodyAPI.Apply(prim)
            mass = UsdPhysics.MassAPI.Apply(prim)
            mass.CreateMassAttr(float(mat.node_mass))
            mass.CreateDiagonalInertiaAttr(Gf.Vec3f(inertia, inertia, inertia))
            mass.CreateCenterOfMassAttr(Gf.Vec3f(0.0, 0.0, 0.0))
            prim.AddAppliedSchema("PhysxRigidBodyAPI")
            for name, value in (
                ("disableGravity", not mat.node_gravity),
                ("linearDamping", float(mat.linear_drag)),
                ("angularDamping", float(mat.angular_drag)),
            ):
                kind = Sdf.ValueTypeNames.Bool if isinstance(value, bool) else FLOAT
                prim.CreateAttribute(f"physxRigidBody:{name}", kind).Set(value)
        if collider[i]:
            sphere = UsdGeom.Sphere.Define(stage, f"/World/Nodes/node_{i}/collider")
            sphere.CreateRadiusAttr(float(r))
            UsdPhysics.CollisionAPI.Apply(sphere.GetPrim())
            UsdShade.MaterialBindingAPI.Apply(sphere.GetPrim()).Bind(
                looks, UsdShade.Tokens.weakerThanDescendants, "physics"
            )
            members.AddTarget(sphere.GetPath())

    model = links.model(top, mat)  # every coefficient, resolved once
    k, c = model.k, model.c
    a_of, b_of = top.links[:, 0], top.links[:, 1]
    built = scene.acting_links()  # two fixed nodes: no joint, as in PhysX
    UsdGeom.Scope.Define(stage, "/World/Links")
    unity = model.name == "unity"
    if mat.joint == "configurable":
        per_degree = np.pi / 180.0  # UsdPhysics counts angles in degrees
        ks, cs, limit, k_limit, c_limit = model.ks, model.cs, model.limit, model.kl, model.cl
    for j in built:
        a, b = int(a_of[j]), int(b_of[j])
        path = f"/World/Links/link_{j}"
        if mat.joint == "spring":
            joint = UsdPhysics.DistanceJoint.Define(stage, path)
            anchor = top.positions[a] - top.positions[b] if unity else np.zeros(3)
            joint.CreateMinDistanceAttr(float(model.lo[j]))  # the law's range
            joint.CreateMaxDistanceAttr(float(model.hi[j]))
            prim = joint.GetPrim()
            prim.AddAppliedSchema("PhysxPhysicsDistanceJointAPI")
            for name, kind, value in (
                ("springEnabled", Sdf.ValueTypeNames.Bool, True),
                ("springStiffness", Sdf.ValueTypeNames.Float, float(k[j])),
                ("springDamping", Sdf.ValueTypeNames.Float, float(c[j])),
            ):
                prim.CreateAttribute(f"physxPhysicsDistanceJoint:{name}", kind).Set(value)
        else:
            joint = UsdPhysics.Joint.Define(stage, path)  # a D6: every axis free but driven
            anchor = top.positions[a] - top.positions[b]
            prim = joint.GetPrim()
            for axis in ("transX", "transY", "transZ"):
                drive = UsdPhysics.DriveAPI.Apply(prim, axis)
                drive.CreateTypeAttr("force")
                drive.CreateStiffnessAttr(float(k[j]))
                drive.CreateDampingAttr(float(c[j]))
                drive.CreateTargetPositionAttr(0.0)
                lim = UsdPhysics.LimitAPI.Apply(prim, axis)
                lim.CreateLowAttr(float(-limit))
                lim.CreateHighAttr(float(limit))
                prim.AddAppliedSchema(f"PhysxLimitAPI:{axis}")
                for name, value in (
                    ("stiffness", float(k_limit[j])),
                    ("damping", float(c_limit[j])),
                ):
                    prim.CreateAttribute(f"physxLimit:{axis}:{name}", Sdf.ValueTypeNames.Float).Set(
                        value
                    )
            for axis in ("rotX", "rotY", "rotZ"):
                drive = UsdPhysics.DriveAPI.Apply(prim, axis)
                drive.CreateTypeAttr("force")
                drive.CreateStiffnessAttr(float(ks * per_degree))
                drive.CreateDampingAttr(float(cs * per_degree))
                drive.CreateTargetPositionAttr(0.0)
        joint.CreateBody0Rel().SetTargets([Sdf.Path(f"/World/Nodes/node_{a}")])
        joint.CreateBody1Rel().SetTargets([Sdf.Path(f"/World/Nodes/node_{b}")])
        joint.CreateLocalPos0Attr(Gf.Vec3f(0.0, 0.0, 0.0))
        joint.CreateLocalPos1Attr(Gf.Vec3f(*map(float, anchor)))
        joint.CreateCollisionEnabledAttr(False)
        if mat.break_force is not None:
            joint.CreateBreakForceAttr(float(mat.break_force))

    UsdGeom.Scope.Define(stage, "/World/Objects")
    for i, obj in enumerate(scene.objects):
        shape = _body(stage, f"/World/Objects/object_{i}", obj)
        pose = np.concatenate([scene.object_position(i), obj.quaternion])
        _set_pose(shape.GetPrim(), pose, None)
        prim = shape.GetPrim()
        UsdPhysics.RigidBodyAPI.Apply(prim)
        UsdPhysics.CollisionAPI.Apply(prim)
        UsdPhysics.MassAPI.Apply(prim).CreateMassAttr(float(obj.mass))
        omat = UsdShade.Material.Define(stage, f"/World/Objects/object_{i}_material")
        api = UsdPhysics.MaterialAPI.Apply(omat.GetPrim())
        api.CreateStaticFrictionAttr(float(obj.friction))
        api.CreateDynamicFrictionAttr(float(obj.friction))
        api.CreateRestitutionAttr(float(obj.bounciness))
        UsdShade.MaterialBindingAPI.Apply(prim).Bind(
            omat, UsdShade.Tokens.weakerThanDescendants, "physics"
        )
    if scene.ground is not None:
        plane = UsdGeom.Plane.Define(stage, "/World/Ground")
        plane.CreateAxisAttr(UsdGeom.Tokens.z)
        plane.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, float(scene.ground.height)))
        UsdPhysics.CollisionAPI.Apply(plane.GetPrim())
    return _save(stage, out)
