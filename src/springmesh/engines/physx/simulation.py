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

import functools
import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from springmesh import links
from springmesh.engines.physx import PROFILES, Options
from springmesh.engines.protocol import (
    State,
    StepDiagnostics,
    check_hull,
    check_node_forces,
    check_pad,
    check_pin_edit,
    check_point,
    check_quaternion,
    drop_position,
)
from springmesh.errors import check_index
from springmesh.scene import Box, RigidObject, Scene, Sphere

with warnings.catch_warnings():  # SAPIEN's renderer looks for Vulkan; physics needs none
    warnings.filterwarnings("ignore", message="Failed to find system libvulkan")
    import sapien
    import sapien.physx as px

NODE_GROUPS = [1, 2, 0, 0]  # collide iff (A0 & B1) | (A1 & B0): nodes never meet nodes
OTHER_GROUPS = [3, 3, 0, 0]


_ZERO3 = np.zeros(3)


def _sphere_inertia(m: float, r: float) -> list[float]:
    return [links.sphere_inertia(m, r)] * 3


class PhysxSimulation:
    """A Scene realised in PhysX. State comes out as numpy arrays in topology order."""

    engine = "physx"

    def __init__(self, scene: Scene, options: Options | None = None) -> None:
        self.scene = scene
        self.options = options or Options()
        self.profile = prof = PROFILES[self.options.profile]
        top, mat = scene.topology, scene.material
        # SAPIEN keeps the scene configuration process-wide and reads it when a system is
        # made: set it right before, for this simulation.
        px.set_scene_config(
            gravity=np.array([0.0, 0.0, -scene.gravity], np.float32),
            bounce_threshold=prof.bounce_threshold,
            enable_tgs=prof.tgs,
        )
        self.system = px.PhysxCpuSystem()
        self.system.timestep = scene.dt
        self._scene = sapien.Scene([self.system])  # keep: its __del__ clears every entity
        self._steps = 0
        self._state_cache: State | None = None  # the state of the current step
        self._node_forces: tuple[np.ndarray, np.ndarray] | None = None  # (indices, forces)
        self.kinematics: list[px.PhysxRigidDynamicComponent] = []  # run-time pads
        self._added: list[RigidObject] = []  # objects dropped in at run time

        fixed = scene.fixed
        self._pinned = fixed.copy()  # kinematic nodes now: fixed, plus run-time pins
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
        built = ~(fixed[top.links[:, 0]] & fixed[top.links[:, 1]])
        self._unbuilt = ~built
        self._joint_of = np.cumsum(built) - 1  # link -> its joint (where built)
        self._broken = np.zeros(top.n_links, bool)
        self.bodies = [
            self._add_object(o, scene.object_position(i)) for i, o in enumerate(scene.objects)
        ]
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
        model = self._links = links.model(top, mat)  # every coefficient, resolved once
        k, c = model.k, model.c
        fixed = scene.fixed
        pos = top.positions
        # Links between two fixed nodes can never act: PhysX would only carry dead rows.
        active = ~(fixed[top.links[:, 0]] & fixed[top.links[:, 1]])
        joints = []
        d6_springs = self.options.spring_joint == "d6"
        self._distance_limits: dict[int, tuple[float, float, float, float]] = {}
        for li in np.flatnonzero(active):
            a, b = (int(x) for x in top.links[li])
            child, parent = self.nodes[a], self.nodes[b]
            offset = sapien.Pose(pos[a] - pos[b])  # A's start centre in B's frame
            if mat.joint == "spring" and mat.spring_model == "unity" and d6_springs:
                # Anchors at both centres, the start offset as the drive's target: PGS solves
                # this where the off-centre anchors of the distance joint defeat it.
                j = px.PhysxDriveComponent(child)
                j.set_parent(parent)
                j.set_pose_in_child(sapien.Pose())
                j.set_pose_in_parent(sapien.Pose())
                j.set_drive_target(offset)
                for axis in "xyz":
                    getattr(j, f"set_drive_property_{axis}")(k[li], c[li], mode="force")
            elif mat.joint == "spring":
                j = px.PhysxDistanceJointComponent(child)
                j.set_parent(parent)
                if mat.spring_model == "unity":
                    j.set_pose_in_child(sapien.Pose())
                    j.set_pose_in_parent(offset)
                # The law's range: [r, r] for the axial spring; Unity's [min, max] widened by
                # its tolerance (SAPIEN fixes PhysX's tolerance at 0: this gives the same
                # force k (d - max - tol) beyond the range).
                j.set_limit(model.lo[li], model.hi[li], k[li], c[li])
                # kept as set: SAPIEN reads back a distance joint's distance, not its limit
                self._distance_limits[li] = (model.lo[li], model.hi[li], k[li], c[li])
            else:
                j = px.PhysxDriveComponent(child)
                j.set_parent(parent)
                j.set_pose_in_child(sapien.Pose())
                j.set_pose_in_parent(offset)
                for axis in "xyz":
                    getattr(j, f"set_drive_property_{axis}")(k[li], c[li], mode="force")
                    getattr(j, f"set_limit_{axis}")(
                        -model.limit, model.limit, model.kl[li], model.cl[li]
                    )
                j.set_drive_property_twist(model.ks, model.cs, mode="force")
                j.set_drive_property_swing(model.ks, model.cs, mode="force")
            child.entity.add_component(j)
            joints.append(j)
        return joints

    def _add_object(self, o: RigidObject, position: np.ndarray) -> px.PhysxRigidDynamicComponent:
        m = px.PhysxMaterial(o.friction, o.friction, o.bounciness)
        body = px.PhysxRigidDynamicComponent()
        if isinstance(o, Box):
            h = o.half_size
            shape = px.PhysxCollisionShapeBox(h.tolist(), m)
            inertia = links.box_inertia(o.mass, h).tolist()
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
        entity.set_pose(sapien.Pose(np.asarray(position, float), list(o.quaternion)))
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
        rows = [order[id(b)] for b in (*self.nodes, *self.bodies)]
        return np.asarray(rows, dtype=np.int64)

    # -- running ----------------------------------------------------------------------------
    @property
    def objects(self) -> tuple[RigidObject, ...]:
        return (*self.scene.objects, *self._added)

    @property
    def time(self) -> float:
        return self._steps * self.scene.dt

    def step(self, n: int = 1) -> None:
        forces = self._node_forces
        tears = self.scene.material.tears
        # A held node is kinematic: a force on it does nothing (PhysX refuses it, loudly).
        forced = () if forces is None else forces[0][~self._pinned[forces[0]]]
        for _ in range(int(n)):
            if forces is not None:
                # PhysX clears applied forces after each step, and SAPIEN's CPU system has no
                # batched call: one call per forced node and step is forced on us.
                for i in forced:
                    self.nodes[i].add_force_torque(forces[1][i], _ZERO3)
            self.system.step()
            if tears:
                self._steps += 1
                self._state_cache = None
                self._tear()
        if not tears:
            self._steps += int(n)
        self._state_cache = None

    def _tear(self) -> None:
        """Disable, for good, the joints whose link passed the material's strain or force
        (PhysX's own break force is not in SAPIEN's API); checked after every step."""
        now = self._links.torn(self.state().node_positions) & ~self._broken
        now[self._unbuilt] = False
        for li in np.flatnonzero(now):  # the few that broke this step
            self.joints[self._joint_of[li]].disable()
        self._broken |= now

    def broken_links(self) -> np.ndarray:
        """(M,) bool in topology link order: the links broken so far."""
        return self._broken.copy()

    # -- LinkForces -----------------------------------------------------------------------
    def node_rotations(self) -> tuple[np.ndarray, np.ndarray]:
        raw = np.frombuffer(self.system.pack(), np.float32).reshape(-1, 13)
        s = raw[self._rows[: len(self.nodes)]].astype(np.float64)
        q, w = s[:, 0:4], s[:, 10:13]
        return q / np.linalg.norm(q, axis=1)[:, None], w

    def link_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """Read back from the joints: a D6 joint's relative pose, drive target, drive and
        limit stiffness and damping, under PhysX's drive law (per axis of the parent's joint
        frame, k (target - x) + c (0 - v), the soft limit's k_l and c_l beyond it); a
        distance joint's anchors and distance, with the limit and its spring as set (SAPIEN
        reads back neither), damped along the distance's rate while the spring acts. The
        velocities are the bodies' (float32 in PhysX)."""
        top = self.scene.topology
        s = self.state()
        x, v = s.node_positions, s.node_velocities
        q, w = self.node_rotations()
        rot = Rotation.from_quat(q, scalar_first=True)
        spring, damper = (np.full((top.n_links, 3), np.nan) for _ in range(2))
        for li in np.flatnonzero(~self._unbuilt):
            j = self.joints[self._joint_of[li]]
            a, b = (int(n) for n in top.links[li])
            r_b = rot[b].as_matrix()
            anchor = j.get_pose_in_parent()
            frame = r_b @ Rotation.from_quat(anchor.q, scalar_first=True).as_matrix()
            at = x[b] + r_b @ anchor.p  # the parent's anchor
            rate = v[a] - v[b] - np.cross(w[b], at - x[b])  # a's centre from the anchor's
            if isinstance(j, px.PhysxDriveComponent):
                e = frame.T @ (x[a] - at) - j.get_drive_target().p
                q_local = frame.T @ (rate - np.cross(w[b], x[a] - at))  # in the turning frame
                f, c = np.zeros(3), np.zeros(3)
                for i, axis in enumerate("xyz"):
                    k_i, c_i, _, _ = getattr(j, f"get_drive_property_{axis}")()
                    low, high, kl, cl = getattr(j, f"get_limit_{axis}")()
                    f[i] = k_i * e[i]
                    c[i] = c_i
                    past = e[i] - high if e[i] > high else (e[i] - low if e[i] < low else 0.0)
                    if past and np.isfinite(high - low):
                        f[i] += kl * past
                        c[i] += cl
                spring[li] = -frame @ f
                damper[li] = -frame @ (c * q_local)
            else:
                lo, hi, k, c = self._distance_limits[li]
                sep = x[a] - at
                d = float(np.linalg.norm(sep))
                n = sep / max(d, 1e-300)
                past = max(d - hi, 0.0) - max(lo - d, 0.0)  # the range spring's excess
                spring[li] = -k * past * n
                acts = links.spring_acts_1(d, lo, hi)  # the law's rule, as PhysX's is
                damper[li] = -c * float(n @ rate) * n if acts else 0.0
        return spring, damper

    def set_node_forces(self, forces: np.ndarray | None) -> None:
        """External forces (N, 3) [N] on the nodes, applied at every step until changed;
        None removes them."""
        if forces is None:
            self._node_forces = None
            return
        f = check_node_forces(forces, len(self.nodes))
        on = np.flatnonzero(np.abs(f).sum(axis=1) > 0)
        for i in on:
            self.nodes[i].wake_up()
        self._node_forces = (on, f)

    def node_forces(self) -> np.ndarray:
        if self._node_forces is None:
            return np.zeros((len(self.nodes), 3))
        return self._node_forces[1].copy()

    def state(self) -> State:
        cache = self._state_cache
        if cache is None:
            raw = np.frombuffer(self.system.pack(), np.float32).reshape(-1, 13)
            s = raw[self._rows].astype(np.float64)
            n = len(self.nodes)
            obj = s[n:]
            cache = State(
                time=self.time,
                node_positions=s[:n, 4:7],
                node_velocities=s[:n, 7:10],
                node_pinned=self._pinned,
                object_poses=np.concatenate([obj[:, 4:7], obj[:, 0:4]], axis=1),
                object_velocities=obj[:, 7:13],
            )
            self._state_cache = cache
        return cache

    def contact_forces(self) -> np.ndarray:
        """(K, 3) net contact force on each object during the last step [N]."""
        out = np.zeros((len(self.bodies), 3))
        if not self.bodies:
            return out
        index = {id(o): i for i, o in enumerate(self.bodies)}
        for contact in self.system.get_contacts():
            b0, b1 = contact.bodies
            for body, sign in ((b0, 1.0), (b1, -1.0)):
                i = index.get(id(body))
                if i is not None:
                    # PhysX reports the impulse on bodies[0] over one step.
                    imp = sum((pt.impulse for pt in contact.points), np.zeros(3))
                    out[i] += sign * np.asarray(imp) / self.scene.dt
        return out

    # -- capabilities: run-time edits and kinematic bodies (never part of the Scene) -----------
    def add_kinematic_box(
        self,
        half_size: np.ndarray | tuple[float, float, float],
        position: np.ndarray | tuple[float, float, float],
        quaternion: np.ndarray | tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
        friction: float = 1.0,
        name: str = "pad",
    ) -> int:
        """A kinematic box (a gripper pad) that touches nodes and objects; returns its index."""
        h = check_pad(half_size, friction)
        at, q = check_point("position", position), check_quaternion(quaternion)
        shape = px.PhysxCollisionShapeBox(h.tolist(), px.PhysxMaterial(friction, friction, 0.0))
        return self._add_kinematic(shape, at, q, name)

    def add_kinematic_mesh(
        self,
        vertices: np.ndarray,
        position: np.ndarray | tuple[float, float, float],
        quaternion: np.ndarray | tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
        friction: float = 1.0,
        name: str = "pad",
    ) -> int:
        """A kinematic body of the convex hull of ``vertices`` (PhysX cooks it, at most 255
        vertices), among the kinematic boxes; returns its index."""
        v = check_hull(vertices, friction)
        at, q = check_point("position", position), check_quaternion(quaternion)
        shape = px.PhysxCollisionShapeConvexMesh(
            v.astype(np.float32), np.ones(3, np.float32), px.PhysxMaterial(friction, friction, 0.0)
        )
        return self._add_kinematic(shape, at, q, name)

    def _add_kinematic(self, shape, at: np.ndarray, q: np.ndarray, name: str) -> int:
        self._configure_shape(shape, OTHER_GROUPS)  # "other" groups: it meets the nodes
        body = px.PhysxRigidDynamicComponent()
        body.attach(shape)
        body.mass = 1.0  # irrelevant for a kinematic body, but PhysX wants one
        self._configure_body(body)
        body.kinematic = True
        entity = sapien.Entity()
        entity.name = name
        entity.add_component(body)
        entity.set_pose(sapien.Pose(at, q))
        self._scene.add_entity(entity)
        kin = self.kinematics
        kin.append(body)
        self._rows = self._pack_rows()  # a new body may shift pack()'s internal order
        self._state_cache = None
        return len(kin) - 1

    def set_kinematic_target(
        self,
        index: int,
        position: np.ndarray | tuple[float, float, float],
        quaternion: np.ndarray | tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
    ) -> None:
        """Where kinematic box ``index`` will be after the next step (PhysX moves it there
        with the implied velocity, so contacts see a moving pad, not a teleport)."""
        body = self.kinematics[check_index("kinematic box", index, len(self.kinematics))]
        at, q = check_point("position", position), check_quaternion(quaternion)
        body.kinematic_target = sapien.Pose(at, q)

    def kinematic_poses(self) -> np.ndarray:
        """(P, 7) poses of the kinematic boxes: position then quaternion (w, x, y, z)."""
        out = np.zeros((len(self.kinematics), 7))
        for i, body in enumerate(self.kinematics):
            pose = body.entity.pose
            out[i, :3], out[i, 3:] = pose.p, pose.q
        return out

    def kinematic_contact_forces(self) -> tuple[np.ndarray, list[set[int]]]:
        """(P, 3) contact force on each kinematic box over the last step [N], and for each box
        the set of node indices it touched (contacts with a zero impulse are skipped)."""
        kin = self.kinematics
        forces = np.zeros((len(kin), 3))
        touched: list[set[int]] = [set() for _ in kin]
        if not kin:
            return forces, touched
        index = {id(b): i for i, b in enumerate(kin)}
        node_index = self._node_index
        for contact in self.system.get_contacts():
            b0, b1 = contact.bodies
            if id(b0) not in index and id(b1) not in index:
                continue  # most contacts are nodes on the ground: skip them cheaply
            imp = sum((pt.impulse for pt in contact.points), np.zeros(3))
            if not np.any(imp):
                continue
            for body, other, sign in ((b0, b1, 1.0), (b1, b0, -1.0)):
                i = index.get(id(body))
                if i is not None:
                    forces[i] += sign * np.asarray(imp) / self.scene.dt
                    n = node_index.get(id(other))
                    if n is not None:
                        touched[i].add(n)
        return forces, touched

    @functools.cached_property
    def diagnostics(self) -> StepDiagnostics:
        """Whether the links are stiffer than PhysX's constraints deliver at this step."""
        _, stiffness = self.scene.stiffest_link()
        warnings = ()
        if stiffness > 1.0:
            # Measured: 5x the oracle's sag at 3.2 (the Fig. 4 cloth), 26x its D_mean at 376.
            warnings = (
                f"PhysX under-delivers links this stiff (dt*sqrt(k_max/m) = {stiffness:.3g} "
                "> 1): its deflections come out too large; the msd engine solves them",
            )
        return StepDiagnostics(stiffness, warnings)

    @functools.cached_property
    def _node_index(self) -> dict[int, int]:
        """Node index of each node body (SAPIEN hands back the same wrapper objects)."""
        return {id(b): i for i, b in enumerate(self.nodes)}

    def add_object(
        self, obj: RigidObject, position: tuple[float, float, float] | None = None
    ) -> int:
        """Drop a new rigid object into the running simulation (at ``position``, or placed
        above the mesh and the objects as they are now); ``scene`` stays as it was built."""
        at = drop_position(self, obj, position)
        self._added.append(obj)
        self.bodies.append(self._add_object(obj, at))
        self._rows = self._pack_rows()
        self._state_cache = None
        return len(self.bodies) - 1

    def set_node_pinned(self, index: int, pinned: bool) -> None:
        """Pin (kinematic, held where it is) or release a node at run time."""
        check_pin_edit(self, index, bool(pinned))
        body = self.nodes[index]
        if self._pinned[index] == bool(pinned):
            return
        body.kinematic = bool(pinned)
        if not pinned:
            body.wake_up()
        self._pinned[index] = bool(pinned)
        self._state_cache = None

    def move_pinned_node(
        self, index: int, position: np.ndarray | tuple[float, float, float]
    ) -> None:
        """Drag a pinned node: it reaches ``position`` over the next step."""
        check_pin_edit(self, index)
        self.nodes[index].kinematic_target = sapien.Pose(check_point("position", position))
