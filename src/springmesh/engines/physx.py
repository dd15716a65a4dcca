"""PhysX 5 through SAPIEN: nodes as rigid bodies, links as PhysX joints (the paper's model).

- node: a PhysxRigidDynamicComponent with a sphere shape; fixed nodes are kinematic.
- Spring Joint: a PhysX distance joint. "unity": anchors coincident at start (A's centre, and
  the same world point in B's frame), limits [min, max] widened by the tolerance, as PhysX does
  for Unity; "axial": anchors at both centres, rest length = initial distance.
- Configurable Joint: a PhysX D6 joint, anchors coincident at start, linear drives (k, c) on
  x, y, z, a soft linear limit of +-L per axis (factor*k, factor*c), angular twist and swing
  drives (k r^2, c r^2) - Unity's default "X and YZ" rotation drive mode.
- The mesh's colliders never collide with each other: PhysX collision groups (node shapes
  carry group bit 1 and accept bit 2; everything else carries and accepts bits 1|2).
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from springmesh.errors import check_choice
from springmesh.scene import Box, Scene, Sphere

warnings.filterwarnings("ignore", message="Failed to find system libvulkan")

import sapien  # noqa: E402
import sapien.physx as px  # noqa: E402

NODE_GROUPS = [1, 2, 0, 0]  # collide iff (A0 & B1) | (A1 & B0): nodes never meet nodes
OTHER_GROUPS = [3, 3, 0, 0]


@dataclasses.dataclass(frozen=True)
class EngineProfile:
    """PhysX solver settings. Bodies and shapes get them one by one; the scene at creation."""

    name: str
    tgs: bool  # TGS solver (else PGS)
    position_iterations: int
    velocity_iterations: int
    contact_offset: float  # [m]
    sleep_threshold: float  # mass-normalised kinetic energy below which a body sleeps
    bounce_threshold: float  # [m/s], relative speed below which contacts do not bounce
    max_depenetration_velocity: float  # [m/s]
    max_angular_velocity: float  # [rad/s]


PROFILES = {
    # The original project's Unity settings (../shared/reference/unity-original.md).
    "unity": EngineProfile("unity", False, 6, 1, 0.01, 0.005, 2.0, 10.0, 7.0),
    # More accurate: TGS, more iterations, no sleeping, no angular speed cap.
    "accurate": EngineProfile("accurate", True, 32, 4, 0.01, 0.0, 2.0, 10.0, 100.0),
}


def _sphere_inertia(m: float, r: float) -> list[float]:
    return [0.4 * m * r * r] * 3


class PhysxSimulation:
    """A Scene realised in PhysX. State comes out as numpy arrays in topology order."""

    engine = "physx"

    def __init__(self, scene: Scene, profile: str = "unity") -> None:
        check_choice("profile", profile, tuple(PROFILES))
        self.scene = scene
        self.profile = PROFILES[profile]
        prof = self.profile
        top, mat = scene.topology, scene.material
        px.set_scene_config(
            gravity=np.array([0.0, 0.0, -scene.gravity], np.float32),
            bounce_threshold=prof.bounce_threshold,
            enable_tgs=prof.tgs,
        )
        self.system = px.PhysxCpuSystem()
        self.system.timestep = scene.dt
        self._scene = sapien.Scene([self.system])  # keep: its __del__ clears every entity
        self._steps = 0

        fixed = scene.fixed
        radius = mat.radius(top)
        node_mat = px.PhysxMaterial(mat.friction, mat.friction, mat.bounciness)
        with_collider = np.ones(top.n_nodes, bool) if mat.colliders == "all" else top.layer == 0
        lock_rot = [False, False, False, True, True, True]
        self.nodes: list[px.PhysxRigidDynamicComponent] = []
        # The engine API takes one body at a time: this loop is forced on us.
        for i, p in enumerate(top.positions):
            body = px.PhysxRigidDynamicComponent()
            if with_collider[i]:
                shape = px.PhysxCollisionShapeSphere(radius, node_mat)
                self._configure_shape(shape, NODE_GROUPS)
                body.attach(shape)
            body.mass = mat.node_mass
            body.inertia = _sphere_inertia(mat.node_mass, radius)
            self._configure_body(body)
            body.linear_damping = mat.linear_drag
            body.angular_damping = mat.angular_drag
            body.disable_gravity = not mat.node_gravity
            if fixed[i]:
                body.kinematic = True
            elif mat.freeze_rotation:
                body.set_locked_motion_axes(lock_rot)
            entity = sapien.Entity()
            entity.name = f"node_{i}"
            entity.add_component(body)
            entity.set_pose(sapien.Pose(p))
            self._scene.add_entity(entity)
            self.nodes.append(body)

        self.joints = self._add_links()
        self.objects = [self._add_object(i) for i in range(len(scene.objects))]
        if scene.ground is not None:
            self._add_ground()
        self._rows = self._pack_rows()

    # -- building -------------------------------------------------------------------------
    def _configure_shape(self, shape: px.PhysxCollisionShape, groups: list[int]) -> None:
        shape.set_collision_groups(groups)
        shape.contact_offset = self.profile.contact_offset
        shape.rest_offset = 0.0

    def _configure_body(self, body: px.PhysxRigidDynamicComponent) -> None:
        prof = self.profile
        body.solver_position_iterations = prof.position_iterations
        body.solver_velocity_iterations = prof.velocity_iterations
        body.sleep_threshold = prof.sleep_threshold
        body.max_depenetration_velocity = prof.max_depenetration_velocity
        body.max_angular_velocity = prof.max_angular_velocity

    def _add_links(self) -> list:
        scene = self.scene
        top, mat = scene.topology, scene.material
        k, c = mat.link_coefficients(top)
        fixed = scene.fixed
        pos = top.positions
        # Links between two fixed nodes can never act: PhysX would only carry dead rows.
        active = ~(fixed[top.links[:, 0]] & fixed[top.links[:, 1]])
        joints = []
        if mat.joint == "configurable":
            ks, cs = mat.angular_coefficients(top)
            limit = top.spacing if mat.linear_limit is None else mat.linear_limit
        for li in np.flatnonzero(active):
            a, b = (int(x) for x in top.links[li])
            child, parent = self.nodes[a], self.nodes[b]
            offset = sapien.Pose(pos[a] - pos[b])  # A's start centre in B's frame
            if mat.joint == "spring":
                j = px.PhysxDistanceJointComponent(child)
                j.set_parent(parent)
                if mat.spring_model == "unity":
                    j.set_pose_in_child(sapien.Pose())
                    j.set_pose_in_parent(offset)
                    # SAPIEN fixes PhysX's tolerance at 0; widening [min, max] by Unity's
                    # tolerance gives the same force k*(d - max - tol) beyond the range.
                    low = max(0.0, mat.min_distance - mat.tolerance) if mat.min_distance else 0.0
                    j.set_limit(low, mat.max_distance + mat.tolerance, k[li], c[li])
                else:
                    r = float(top.rest_length[li])
                    j.set_limit(r, r, k[li], c[li])
            else:
                j = px.PhysxDriveComponent(child)
                j.set_parent(parent)
                j.set_pose_in_child(sapien.Pose())
                j.set_pose_in_parent(offset)
                for axis in "xyz":
                    getattr(j, f"set_drive_property_{axis}")(k[li], c[li], mode="force")
                    getattr(j, f"set_limit_{axis}")(
                        -limit, limit, mat.limit_factor * k[li], mat.limit_factor * c[li]
                    )
                j.set_drive_property_twist(ks, cs, mode="force")
                j.set_drive_property_swing(ks, cs, mode="force")
            child.entity.add_component(j)
            joints.append(j)
        return joints

    def _add_object(self, i: int) -> px.PhysxRigidDynamicComponent:
        o = self.scene.objects[i]
        m = px.PhysxMaterial(o.friction, o.friction, o.bounciness)
        body = px.PhysxRigidDynamicComponent()
        if isinstance(o, Box):
            h = o.half_size
            shape = px.PhysxCollisionShapeBox(h.tolist(), m)
            inertia = [o.mass / 3 * (h[1] ** 2 + h[2] ** 2), o.mass / 3 * (h[0] ** 2 + h[2] ** 2)]
            inertia.append(o.mass / 3 * (h[0] ** 2 + h[1] ** 2))
        else:
            assert isinstance(o, Sphere)
            shape = px.PhysxCollisionShapeSphere(o.radius, m)
            inertia = _sphere_inertia(o.mass, o.radius)
        self._configure_shape(shape, OTHER_GROUPS)
        body.attach(shape)
        body.mass = o.mass
        body.inertia = inertia
        self._configure_body(body)
        entity = sapien.Entity()
        entity.name = o.name
        entity.add_component(body)
        entity.set_pose(sapien.Pose(self.scene.object_position(i), list(o.quaternion)))
        self._scene.add_entity(entity)
        return body

    def _add_ground(self) -> None:
        g = self.scene.ground
        shape = px.PhysxCollisionShapePlane(px.PhysxMaterial(g.friction, g.friction, 0.0))
        self._configure_shape(shape, OTHER_GROUPS)
        body = px.PhysxRigidStaticComponent()
        body.attach(shape)
        entity = sapien.Entity()
        entity.name = g.name
        entity.add_component(body)
        # A PhysX plane's normal is +x: turn it to +z.
        entity.set_pose(sapien.Pose([0, 0, g.height], [0.7071068, 0, -0.7071068, 0]))
        self._scene.add_entity(entity)

    def _pack_rows(self) -> np.ndarray:
        """Rows of system.pack() for nodes then objects (pack follows an internal order)."""
        # SAPIEN hands back the same Python wrapper for a component, so identity matches.
        order = {id(c): r for r, c in enumerate(self.system.get_rigid_dynamic_components())}
        rows = [order[id(b)] for b in (*self.nodes, *self.objects)]
        return np.asarray(rows, dtype=np.int64)

    # -- running ----------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self._steps * self.scene.dt

    def step(self, n: int = 1) -> None:
        for _ in range(int(n)):
            self.system.step()
        self._steps += int(n)
        self._state_cache = None

    def _state(self) -> np.ndarray:
        cache = getattr(self, "_state_cache", None)
        if cache is None:
            raw = np.frombuffer(self.system.pack(), np.float32).reshape(-1, 13)
            cache = raw[self._rows].astype(np.float64)
            self._state_cache = cache
        return cache

    def node_positions(self) -> np.ndarray:
        return self._state()[: len(self.nodes), 4:7].copy()

    def node_velocities(self) -> np.ndarray:
        return self._state()[: len(self.nodes), 7:10].copy()

    def object_poses(self) -> np.ndarray:
        s = self._state()[len(self.nodes) :]
        return np.concatenate([s[:, 4:7], s[:, 0:4]], axis=1)

    def object_velocities(self) -> np.ndarray:
        return self._state()[len(self.nodes) :, 7:10].copy()

    def contact_forces(self) -> np.ndarray:
        """(K, 3) net contact force on each object during the last step [N]."""
        out = np.zeros((len(self.objects), 3))
        if not self.objects:
            return out
        index = {id(o): i for i, o in enumerate(self.objects)}
        for contact in self.system.get_contacts():
            b0, b1 = contact.bodies
            for body, sign in ((b0, 1.0), (b1, -1.0)):
                i = index.get(id(body))
                if i is not None:
                    # PhysX reports the impulse on bodies[0] over one step.
                    imp = sum((pt.impulse for pt in contact.points), np.zeros(3))
                    out[i] += sign * np.asarray(imp) / self.scene.dt
        return out
