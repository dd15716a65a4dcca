"""The MuJoCo realization: the scene's MJCF (``mjcf``) compiled and stepped by MuJoCo.

State comes out of ``qpos``/``qvel`` as numpy arrays in topology order (MuJoCo's body
positions after ``mj_step`` are those of the step's start). What MuJoCo has no element for
is done here, vectorised over the model's arrays between steps:

- Unity's dead band: a tendon damps everywhere, the law only where the spring acts, so the
  dampers are switched per substep from the tendons' lengths;
- run-time pins and kinematic pads: a huge armature (immovable to the contact solver and
  the implicit dampers), driven each substep by the velocity that takes them to their
  target and put exactly there after it (a mocap body has no velocity: it pushes nothing);
- tearing and strain-dependent links: the tendons' stiffness and damping arrays;
- a blow-up: MuJoCo resets its data on a non-finite acceleration, so the reset is caught
  and the state reads NaN from then on (the guard above the engines names the cause).
Run-time objects and pads are added to the spec and recompiled, which keeps the state of
everything already there.
"""

from __future__ import annotations

import copy
import functools

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from springmesh import links
from springmesh.engines.mujoco import Options, mjcf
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
    unturned,
)
from springmesh.errors import ParameterError, UnsupportedSceneError, check_index, check_real
from springmesh.links import laws
from springmesh.rotations import slerp
from springmesh.scene import RigidObject, Scene

PIN_ARMATURE = 1e9  # times the node's mass (inertia): a pinned node does not yield in a step
# A kinematic body's dofs (pads, models) [kg, kg m^2]: at 1e9 MuJoCo's solver kicked the node
# between the Franka hand's model pads, and the SmartGripper's mesh pads, at first contact
# (its velocity grew 4-40x a substep, the node flew off; box pads happened to hold); 1e6 is
# stable for all, box pads grasp as at 1e9, and 20 N moves a pad 2.5e-8 m/s in a substep,
# undone by the drive after it.
KINEMATIC_ARMATURE = 1e6
# h*sqrt(k_max/m) above which MuJoCo's explicit springs are flagged: a node joins up to eight
# links, so its own frequency is up to about 3x one link's, and semi-implicit Euler needs
# h*omega < 2.
STIFFNESS_LIMIT = 0.5
TURNING_LIMIT = 1.0  # the same for a rotating node's turn against its anchors
GIMBAL_WARNING = np.radians(60.0)  # a rotating node's middle (z) hinge angle worth a warning
_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


@functools.cache
def _quiet() -> None:
    """MuJoCo prints its warnings; springmesh reads them from the data instead (the CLI's
    errors are one line)."""
    mujoco.set_mju_user_warning(lambda msg: None)


class MujocoSimulation:
    """A Scene realised in MuJoCo."""

    engine = "mujoco"

    def __init__(self, scene: Scene, options: Options | None = None) -> None:
        _quiet()
        self.scene = scene
        self.options = options or Options()
        top, mat = scene.topology, scene.material
        self._steps = 0
        self._blown = False
        self._added: list[RigidObject] = []
        self._pads: list[np.ndarray] = []  # each kinematic box's target pose (7,)
        self._models: list[_Model] = []  # kinematic articulated models (a gripper's own)
        self._forces = np.zeros((top.n_nodes, 3))
        self._pinned = scene.fixed.copy()
        self._pin_at: dict[int, np.ndarray] = {}  # run-time pins: node -> its qpos values
        self._drag: dict[int, np.ndarray] = {}  # node -> where it is to be after the next step
        self._broken = np.zeros(top.n_links, bool)
        self._built = mjcf.built_links(scene)
        self._is_built = np.zeros(top.n_links, bool)  # False: two fixed nodes, no tendon
        self._is_built[self._built] = True
        self._rotating = mjcf.rotating(scene)
        self._links = links.model(top, mat)  # every coefficient, resolved once
        self._k0, self._c0 = self._links.k, self._links.c
        # Unity's Spring Joint: the range [lo, hi] in which neither spring nor damper acts
        # (laws.spring_acts_1).
        self._band = None
        if self._links.name == "unity":
            self._band = (float(self._links.lo[0]), float(self._links.hi[0]))
        xml = mjcf.scene_xml(scene, self.options)
        self.spec = mujoco.MjSpec.from_string(xml)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        self._layout()
        mujoco.mj_forward(self.model, self.data)

    # -- where things are in the model --------------------------------------------------------
    def _layout(self) -> None:
        """Index arrays into qpos / qvel / the tendons (again after every recompile)."""
        m, top = self.model, self.scene.topology
        n = top.n_nodes
        body = np.arange(1, n + 1)  # the nodes are the first bodies after the world
        assert m.body(n).name == f"node_{n - 1}"
        self._node_body = body
        self._free = ~self.scene.fixed
        jnt = m.body_jntadr[body[self._free]]
        self._node_origin = m.body_pos[body].copy()
        per = 6 if self._rotating else 3  # 3 slides, then a rotating node's 3 hinges
        self._q_node = np.full((n, per), -1)  # every joint coordinate of a node
        self._q_node[self._free] = m.jnt_qposadr[jnt][:, None] + np.arange(per)
        self._v_node = np.full((n, per), -1)
        self._v_node[self._free] = m.jnt_dofadr[jnt][:, None] + np.arange(per)
        self._q_trans = self._q_node[self._free, :3]  # (F, 3) the free nodes' slides
        self._v_trans = self._v_node[self._free, :3]
        k = len(self.objects)
        obj_body = np.array([m.body(f"object_{i}").id for i in range(k)], dtype=int)
        self._obj_body = obj_body
        self._q_obj = m.jnt_qposadr[m.body_jntadr[obj_body]]
        self._v_obj = m.jnt_dofadr[m.body_jntadr[obj_body]]
        self._pad_body = np.array([m.body(f"pad_{i}").id for i in range(len(self._pads))], int)
        self._q_pad = m.jnt_qposadr[m.body_jntadr[self._pad_body]]
        self._v_pad = m.jnt_dofadr[m.body_jntadr[self._pad_body]]
        # body -> node index (-1: not a node), object index, pad index
        nb = m.nbody
        self._node_of = np.full(nb, -1)
        self._node_of[body] = np.arange(n)
        self._obj_of = np.full(nb, -1)
        self._obj_of[obj_body] = np.arange(k)
        self._pad_of = np.full(nb, -1)
        self._pad_of[self._pad_body] = np.arange(len(self._pads))
        self._group_of = np.full(nb, -1)  # body -> its kinematic model's group (all models')
        first = 0
        for km in self._models:
            km.locate(m)
            for g, bodies in enumerate(km.group_bodies):
                self._group_of[bodies] = first + g
            first += len(km.groups)
        # Tendons of each built link, in the order mjcf writes them.
        b = len(self._built)
        self._ten_link = np.arange(b)  # the link's own tendon (spring or linear drive)
        configurable = self.scene.material.joint == "configurable"
        # A Unity Spring Joint's damper: a tendon of its own, after the springs (mjcf).
        self._ten_damper = np.arange(b, 2 * b) if self._band is not None else None
        self._ten_limit = np.arange(b, 2 * b) if configurable else None
        # A rotating Configurable Joint's three hinge-angle tendons, after the limits.
        self._ten_angular = 2 * b + np.arange(3 * b) if configurable and self._rotating else None
        self._apply_model_edits()

    def _apply_model_edits(self) -> None:
        """What lives in the model's arrays rather than the MJCF: pins, broken links."""
        m, mat = self.model, self.scene.material
        arm = np.zeros(m.nv)
        for i in self._pin_at:
            dofs = self._v_node[i]
            arm[dofs[:3]] = PIN_ARMATURE * mat.node_mass
            arm[dofs[3:]] = PIN_ARMATURE * links.node_inertia(mat, self.scene.topology)
        for v in self._v_pad:  # a kinematic box: its 6 dofs do not yield either
            arm[v : v + 6] = KINEMATIC_ARMATURE
        for km in self._models:  # nor do a kinematic model's root and joints
            arm[km.v_root : km.v_root + 6] = KINEMATIC_ARMATURE
            arm[km.v_joint] = KINEMATIC_ARMATURE
        m.dof_armature[:] = arm
        self._set_coefficients()

    def _set_coefficients(self, strain: np.ndarray | None = None) -> None:
        """Tendon stiffness and damping of every built link: the material's (strain-dependent
        where it says so), zero where torn."""
        m, mat = self.model, self.scene.material
        k, c = self._k0[self._built], self._c0[self._built]
        if strain is not None:
            k, c = links.strain_coefficients(k, c, strain[self._built], mat)
        alive = ~self._broken[self._built]
        m.tendon_stiffness[self._ten_link] = k * alive
        self._damping = c * alive  # the links' dampers where they act (see _dead_band)
        damper = self._ten_link if self._ten_damper is None else self._ten_damper
        m.tendon_damping[damper] = self._damping
        if self._ten_limit is not None:
            m.tendon_stiffness[self._ten_limit] = links.cj_limit_coefficients(mat, k, c)[0] * alive
        if self._ten_angular is not None:
            ks, cs = self._links.ks, self._links.cs
            m.tendon_stiffness[self._ten_angular] = ks * np.repeat(alive, 3)
            m.tendon_damping[self._ten_angular] = cs * np.repeat(alive, 3)

    # -- the protocol -------------------------------------------------------------------------
    @property
    def objects(self) -> tuple[RigidObject, ...]:
        return (*self.scene.objects, *self._added)

    @property
    def time(self) -> float:
        return self._steps * self.scene.dt

    def step(self, n: int = 1) -> None:
        m, d = self.model, self.data
        mat = self.scene.material
        sub = self.options.substeps
        per_step = bool(self._pin_at or self._pads or self._models)
        per_step |= mat.strain_dependent or mat.tears or self._band is not None
        if not per_step and not self._blown:
            before = d.warning[_BADQACC].number
            mujoco.mj_step(m, d, nstep=int(n) * sub)
            self._steps += int(n)
            self._blown |= d.warning[_BADQACC].number > before
            return
        for _ in range(int(n)):
            if mat.strain_dependent:
                self._set_coefficients(self._links.strain(*self._law_args()))
            start = self._kinematic_start()
            for k in range(sub):
                self._drive_kinematics(start, (k + 1) / sub)
                if self._band is not None:
                    self._dead_band()
                before = d.warning[_BADQACC].number
                mujoco.mj_step(m, d)
                self._blown |= d.warning[_BADQACC].number > before
                self._drive_kinematics(start, (k + 1) / sub, hold=True)
            self._drag.clear()
            self._steps += 1
            if mat.tears:
                self._tear()

    def _dead_band(self) -> None:
        """Unity's Spring Joint damps only where its spring acts, outside [lo, hi]; a MuJoCo
        tendon damps everywhere. Switched per substep from the tendons' lengths (those of the
        last substep): measured on the Fig. 4 cloth, always-on dampers kept the nodes
        creeping through the dead band, 0.21 m of the oracle's 0.25 m sag after 20 s. The
        damper is a tendon of its own (mjcf): MuJoCo 4.1's switch on a banded tendon caps
        the damper explicitly, and the stiff dead-band test blew up under it."""
        lo, hi = self._band
        acts = laws.spring_acts_1(self.data.ten_length[self._ten_link], lo, hi)
        self.model.tendon_damping[self._ten_damper] = self._damping * acts

    def _law_args(self):
        """What the link model's strain and tearing rule read: node positions, orientations."""
        return self.state().node_positions, self._node_quats()

    def _node_quats(self) -> np.ndarray | None:
        """(N, 4) node orientations (w, x, y, z) from their hinge angles, or None."""
        if not self._rotating:
            return None
        angles = np.zeros((self.scene.topology.n_nodes, 3))
        angles[self._free] = self.data.qpos[self._q_node[self._free, 3:]]
        # The hinges compose in the body's turning frame: intrinsic x, z, y.
        return Rotation.from_euler("XZY", angles).as_quat(scalar_first=True)

    def _kinematic_start(self) -> list[np.ndarray]:
        """Where each kinematic box is at the start of a step (its pose, 7), then each
        kinematic model (its root's pose, then its joints' values)."""
        q = self.data.qpos
        return [q[a : a + 7].copy() for a in self._q_pad] + [
            np.concatenate([q[km.q_root : km.q_root + 7], q[km.q_joint]]) for km in self._models
        ]

    def _drive_free(self, q: int, v: int, start, target, frac: float, hold: bool) -> None:
        """A kinematic free joint (qpos at ``q``, qvel at ``v``) ``frac`` of the way from pose
        ``start`` to ``target`` (7 each): see :meth:`_drive_kinematics`."""
        qpos, qvel = self.data.qpos, self.data.qvel
        h = self.model.opt.timestep
        at = start[:3] + frac * (target[:3] - start[:3])
        turn = slerp(start[3:7], target[3:7], frac)
        if hold:  # the armature keeps it on course; only the step's end is put exact
            if frac == 1.0:
                qpos[q : q + 3], qpos[q + 3 : q + 7] = at, turn
            return
        qvel[v : v + 3] = (at - qpos[q : q + 3]) / h
        now = Rotation.from_quat(qpos[q + 3 : q + 7], scalar_first=True)
        rel = now.inv() * Rotation.from_quat(turn, scalar_first=True)
        qvel[v + 3 : v + 6] = rel.as_rotvec() / h  # a free joint's: in the body frame

    def _drive_kinematics(self, start: list[np.ndarray], frac: float, hold: bool = False) -> None:
        """The pinned nodes and kinematic boxes, ``frac`` of the way through a step: before a
        substep (``hold`` False) the velocities that take them to where they must be after it
        (zero for one held still), so contacts and dampers see them move. After it (``hold``)
        a pinned node is put exactly there, at rest; a box only at the step's end, and it
        keeps its velocity (zeroed after every substep, a held cloth crept out of the pads:
        lift 0.895 against 0.961)."""
        qpos, qvel = self.data.qpos, self.data.qvel
        h = self.model.opt.timestep
        for i, target in enumerate(self._pads):
            self._drive_free(self._q_pad[i], self._v_pad[i], start[i], target, frac, hold)
        for km, begin in zip(self._models, start[len(self._pads) :], strict=True):
            self._drive_free(km.q_root, km.v_root, begin, km.target, frac, hold)
            want = begin[7:] + frac * (km.target[7:] - begin[7:])
            if not hold:
                qvel[km.v_joint] = (want - qpos[km.q_joint]) / h
            elif frac == 1.0:
                qpos[km.q_joint] = want
        for i, pin in self._pin_at.items():
            want = pin.copy()
            if i in self._drag:
                want[:3] += frac * (self._drag[i] - self._node_origin[i] - pin[:3])
            q, v = self._q_node[i], self._v_node[i]
            if hold:
                qpos[q], qvel[v] = want, 0.0
                if frac == 1.0:
                    pin[:] = want
            else:
                qvel[v] = 0.0
                qvel[v[:3]] = (want[:3] - qpos[q[:3]]) / h

    def _tear(self) -> None:
        now = self._links.torn(*self._law_args()) & ~self._broken & self._is_built
        if now.any():
            self._broken |= now
            self._set_coefficients()

    def broken_links(self) -> np.ndarray:
        """(M,) bool in topology link order: the links broken so far."""
        return self._broken.copy()

    # -- LinkForces -----------------------------------------------------------------------
    def _forward(self):
        """A copy of the data with every derived quantity of the current state (after a step
        MuJoCo's tendon lengths are those before it); the simulation is not touched."""
        d = copy.copy(self.data)
        mujoco.mj_forward(self.model, d)
        return d

    def node_rotations(self) -> tuple[np.ndarray, np.ndarray]:
        q = self._node_quats()
        if q is None:
            return unturned(self.scene.topology.n_nodes)
        return q, self._forward().cvel[self._node_body, :3].copy()  # world angular velocity

    def link_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """Read back from the tendons: each spatial tendon's passive force, its stiffness
        beyond its spring length range and its damping of its rate, along its direction at
        the child's site (the linear drive and the soft limit, radial, of a Configurable
        Joint; the spring and, for Unity's, its separate damper tendon, of a Spring Joint)."""
        m, d = self.model, self._forward()
        spring, damper = (np.full((self.scene.topology.n_links, 3), np.nan) for _ in range(2))

        def on_child(tendons):
            """(B, 3) unit d length / d (child's site) and (B,) passive spring and damper
            forces along the length, of each of these spatial tendons (two sites each)."""
            adr = m.tendon_adr[tendons]
            first, second = m.wrap_objid[adr], m.wrap_objid[adr + 1]
            sep = d.site_xpos[first] - d.site_xpos[second]
            u = sep / np.maximum(np.linalg.norm(sep, axis=1), 1e-300)[:, None]
            length, (lo, hi) = d.ten_length[tendons], m.tendon_lengthspring[tendons].T
            beyond = np.where(length > hi, length - hi, np.where(length < lo, length - lo, 0.0))
            f_spring = -m.tendon_stiffness[tendons] * beyond
            return u, f_spring, -m.tendon_damping[tendons] * d.ten_velocity[tendons]

        u, f, c = on_child(self._ten_link)
        spring[self._built] = f[:, None] * u
        damper[self._built] = c[:, None] * u
        if self._ten_limit is not None:
            u, f, c = on_child(self._ten_limit)
            spring[self._built] += f[:, None] * u
            damper[self._built] += c[:, None] * u
        if self._ten_damper is not None:
            u, _, c = on_child(self._ten_damper)
            damper[self._built] += c[:, None] * u
        return spring, damper

    def state(self) -> State:
        d = self.data
        pos = self._node_origin.copy()
        vel = np.zeros_like(pos)
        pos[self._free] += d.qpos[self._q_trans]
        vel[self._free] = d.qvel[self._v_trans]
        q = d.qpos[self._q_obj[:, None] + np.arange(7)] if len(self._q_obj) else np.zeros((0, 7))
        v = d.qvel[self._v_obj[:, None] + np.arange(6)] if len(self._v_obj) else np.zeros((0, 6))
        v = v.copy()
        if len(v):  # a free joint's angular velocity is in the body's frame: turn it to world
            v[:, 3:] = Rotation.from_quat(q[:, 3:], scalar_first=True).apply(v[:, 3:])
        if self._blown:
            pos = np.full_like(pos, np.nan)
        return State(
            time=self.time,
            node_positions=pos,
            node_velocities=vel,
            node_pinned=self._pinned,
            object_poses=q,
            object_velocities=v,
        )

    def _contact_bodies(self) -> tuple[np.ndarray, np.ndarray]:
        """The two bodies of each contact of the last step."""
        geom = self.data.contact.geom[: self.data.ncon].reshape(-1, 2)
        return self.model.geom_bodyid[geom[:, 0]], self.model.geom_bodyid[geom[:, 1]]

    def _contact_force(self, i: int) -> np.ndarray:
        """World force that contact i's first geom exerts on its second [N]."""
        f6 = np.zeros(6)
        mujoco.mj_contactForce(self.model, self.data, i, f6)
        frame = self.data.contact.frame[i].reshape(3, 3)  # rows: normal, tangents
        return frame.T @ f6[:3]

    def _net_forces(self, owner: np.ndarray, count: int, touched: list[set[int]] | None = None):
        """(count, 3) net contact force on each owner (indexed per body by ``owner``)."""
        out = np.zeros((count, 3))
        b1, b2 = self._contact_bodies()
        if count == 0 or len(b1) == 0:
            return out
        hits = np.flatnonzero((owner[b1] >= 0) | (owner[b2] >= 0))
        for i in hits:  # only the contacts of the owners: few
            f = self._contact_force(int(i))
            for body, other, sign in ((b2[i], b1[i], 1.0), (b1[i], b2[i], -1.0)):
                o = owner[body]
                if o >= 0:
                    out[o] += sign * f
                    if touched is not None and self._node_of[other] >= 0 and np.any(f):
                        touched[o].add(int(self._node_of[other]))
        return out

    def contact_forces(self) -> np.ndarray:
        """(K, 3) net contact force on each object during the last step [N]."""
        return self._net_forces(self._obj_of, len(self.objects))

    def set_node_forces(self, forces: np.ndarray | None) -> None:
        n = self.scene.topology.n_nodes
        f = np.zeros((n, 3)) if forces is None else check_node_forces(forces, n)
        self._forces = f
        self.data.xfrc_applied[self._node_body, :3] = f

    def node_forces(self) -> np.ndarray:
        return self._forces.copy()

    @property
    def diagnostics(self) -> StepDiagnostics:
        """How far to trust the answer: the stiffest link against MuJoCo's explicit springs
        at its step, rotating nodes near their hinges' lock, and a Configurable Joint's soft
        limit acting, where MuJoCo's differs from the law (checked when asked)."""
        k_max, _ = self.scene.stiffest_link()
        h = self.model.opt.timestep
        stiffness = h * float(np.sqrt(k_max / self.scene.material.node_mass))
        warnings = []
        if stiffness > STIFFNESS_LIMIT:
            warnings.append(
                f"MuJoCo integrates springs explicitly and h*sqrt(k_max/m) = {stiffness:.3g} > "
                f"{STIFFNESS_LIMIT:g} at its step h = {h:g} s: the answer may be unstable or "
                "inaccurate; raise the substeps option, or use the msd engine"
            )
        turning = self._turning_stiffness(h)
        if turning > TURNING_LIMIT:
            warnings.append(
                f"a rotating node turns against its links' anchors at h*sqrt(K/I) = "
                f"{turning:.3g} > {TURNING_LIMIT:g} (K: k |anchor|^2 of the links it anchors, "
                "I: its 2/5 m r^2): MuJoCo's explicit springs may blow up; raise the substeps "
                "option, or freeze rotation"
            )
        if self._rotating and self._free.any():
            middle = np.abs(self.data.qpos[self._q_node[self._free, 4]]).max()
            if middle > GIMBAL_WARNING:
                warnings.append(
                    f"a node has turned {np.degrees(middle):.0f} deg about its middle hinge: "
                    "near 90 deg its hinges lock and its angular drive is no longer the law's"
                )
        if self._ten_limit is not None:
            # where the Configurable Joint's soft limit acts, MuJoCo's is not the law's
            length = self.data.ten_length[self._ten_limit]
            beyond = int((length > self._links.limit).sum())
            if beyond:
                warnings.append(
                    f"the soft linear limit acts on {beyond} links: MuJoCo's is radial (on |e|) "
                    "and undamped, the law's acts per axis with its damper (docs/oracle.md)"
                )
        return StepDiagnostics(stiffness, tuple(warnings))

    def _turning_stiffness(self, h: float) -> float:
        """h*sqrt(K/I) of the stiffest rotating node: a Configurable Joint's anchor sits on its
        parent node where the child started, so the parent's turn moves it by |anchor| per
        radian; with a collider radius well under the spacing, K = sum k |anchor|^2 dwarfs
        the sphere's inertia (the grasp's cloth: 3.9 at h = 0.0025 s, and it blew up)."""
        if not self._rotating:
            return 0.0
        top, mat = self.scene.topology, self.scene.material
        j = self._built
        arm = top.positions[top.links[j, 0]] - top.positions[top.links[j, 1]]
        per_link = self._k0[j] * np.einsum("ij,ij->i", arm, arm)
        turning = np.bincount(top.links[j, 1], per_link, minlength=top.n_nodes)
        inertia = links.node_inertia(mat, top)
        return h * float(np.sqrt(turning[self._free].max(initial=0.0) / inertia))

    # -- capabilities ---------------------------------------------------------------------------
    def _recompile(self) -> None:
        self.model, self.data = self.spec.recompile(self.model, self.data)
        self._layout()
        self.data.xfrc_applied[self._node_body, :3] = self._forces

    def add_object(
        self, obj: RigidObject, position: tuple[float, float, float] | None = None
    ) -> int:
        """Drop a new rigid object into the running simulation (at ``position``, or placed
        above the mesh and the objects as they are now); ``scene`` stays as it was built."""
        at = drop_position(self, obj, position)
        k = len(self.objects)
        xml = mjcf.object_xml(k, obj, at, mjcf.contact_xml(self.options))
        part = mujoco.MjSpec.from_string(f"<mujoco><worldbody>{xml}</worldbody></mujoco>")
        frame = self.spec.worldbody.add_frame()
        frame.attach_body(part.body(f"object_{k}"), "", "")
        self._added.append(obj)
        self._recompile()
        return k

    def set_node_pinned(self, index: int, pinned: bool) -> None:
        """Pin a node where it is (its joints held) or release it."""
        check_pin_edit(self, index, bool(pinned))
        if self._pinned[index] == bool(pinned):
            return
        if pinned:
            self._pin_at[index] = self.data.qpos[self._q_node[index]].copy()
            self.data.qvel[self._v_node[index]] = 0.0
        else:
            del self._pin_at[index]
            self._drag.pop(index, None)
        self._pinned[index] = bool(pinned)
        self._apply_model_edits()

    def move_pinned_node(self, index: int, position) -> None:
        """Drag a pinned node: it reaches ``position`` over the next step."""
        check_pin_edit(self, index)
        self._drag[int(index)] = check_point("position", position)

    def add_kinematic_box(
        self,
        half_size,
        position,
        quaternion=(1.0, 0.0, 0.0, 0.0),
        friction: float = 1.0,
        name: str = "pad",
    ) -> int:
        """A kinematic box (a gripper pad) that touches nodes and objects; its index.

        Not a mocap body: MuJoCo gives a mocap body no velocity, so its contacts neither push
        nor carry by friction (measured: a pad at 1 m/s left a ball where it was). It is a
        free body of huge armature, driven to its target each step with the velocity that
        takes it there, and put exactly there after the step."""
        h = check_pad(half_size, friction)
        return self._add_pad(position, quaternion, friction, type=mujoco.mjtGeom.mjGEOM_BOX,
                             size=h)  # fmt: skip

    def add_kinematic_mesh(
        self,
        vertices,
        position,
        quaternion=(1.0, 0.0, 0.0, 0.0),
        friction: float = 1.0,
        name: str = "pad",
    ) -> int:
        """A kinematic body of the convex hull of ``vertices`` (MuJoCo's mesh collision is
        its hull), among the kinematic boxes; its index."""
        v = check_hull(vertices, friction)
        i = len(self._pads)
        self.spec.add_mesh(name=f"pad_{i}", uservert=v.ravel().tolist())
        return self._add_pad(position, quaternion, friction, type=mujoco.mjtGeom.mjGEOM_MESH,
                             meshname=f"pad_{i}")  # fmt: skip

    def _add_pad(self, position, quaternion, friction: float, **geom) -> int:
        at, q = check_point("position", position), check_quaternion(quaternion)
        i = len(self._pads)
        solref, solimp = mjcf.contact_params(self.options)
        body = self.spec.worldbody.add_body(name=f"pad_{i}", pos=at, quat=q, gravcomp=1.0)
        body.add_freejoint(name=f"pad_{i}")
        body.add_geom(
            name=f"pad_{i}", mass=1.0, friction=[friction, 0, 0], condim=3, contype=3,
            conaffinity=3, solref=solref, solimp=solimp, **geom,
        )  # fmt: skip
        # As a PhysX kinematic body, a pad does not meet the static world (the ground).
        self.spec.add_exclude(bodyname1="world", bodyname2=f"pad_{i}")
        self._pads.append(np.concatenate([at, q]))
        self._recompile()
        return i

    def set_kinematic_target(self, index: int, position, quaternion=(1.0, 0.0, 0.0, 0.0)) -> None:
        """Where box ``index`` will be after the next step (moved there, not teleported)."""
        i = check_index("kinematic box", index, len(self._pads))
        at, q = check_point("position", position), check_quaternion(quaternion)
        self._pads[i] = np.concatenate([at, q])

    def kinematic_poses(self) -> np.ndarray:
        """(P, 7) poses of the kinematic boxes: position then quaternion (w, x, y, z)."""
        q = self._q_pad[:, None] + np.arange(7)
        return self.data.qpos[q].copy() if len(q) else np.zeros((0, 7))

    def kinematic_contact_forces(self) -> tuple[np.ndarray, list[set[int]]]:
        """(P, 3) contact force on each box over the last step [N], and the nodes it touched."""
        touched: list[set[int]] = [set() for _ in self._pads]
        forces = self._net_forces(self._pad_of, len(self._pads), touched)
        return forces, touched

    # -- KinematicModels ------------------------------------------------------------------
    def add_kinematic_model(
        self,
        text: str,
        position,
        quaternion,
        joints,
        groups,
        name: str = "model",
    ) -> int:
        """A model read whole (MJCF, or URDF) attached beside the material, moved
        kinematically as a pad is: its root body floats on a free joint, it and every joint
        of huge armature, driven to their targets each step; its index.

        What would fight the imposed motion is taken out: actuators, tendons (the 2F-85's
        couplers), equality constraints, joint limits, damping, friction loss and springs;
        gravity is compensated. Its collision geoms get this engine's contact (solref,
        solimp, condim 3; the model's friction kept) and meet the nodes and objects, never
        each other (robosuite's 2F-85 base is 19 mm into its own knuckles) nor the static
        world (as a pad)."""
        at, q = check_point("position", position), check_quaternion(quaternion)
        i = len(self._models)
        prefix = f"{name}_{i}/"
        try:
            child = mujoco.MjSpec.from_string(text)
        except ValueError as e:
            raise ParameterError("model", name, f"must be MJCF or URDF MuJoCo reads: {e}") from e
        root = child.worldbody.first_body()
        if root is None:
            raise ParameterError("model", name, "has no body")
        for element in (*child.actuators, *child.tendons, *child.equalities, *child.sensors,
                        *child.keys):  # fmt: skip
            child.delete(element)
        scalar = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
        for j in child.joints:
            if j.type not in scalar:
                raise UnsupportedSceneError(
                    f"kinematic model {name!r}: joint {j.name!r} is not a hinge or a slide"
                )
            j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
            j.damping, j.stiffness = np.zeros(3), np.zeros(3)  # MuJoCo 4.1: polynomials
            j.frictionloss, j.armature = 0.0, 0.0
        bodies = [b for b in child.bodies if b.name != "world"]
        for b in bodies:
            b.gravcomp = 1.0
        mjcf.model_contacts(child, self.options)
        for g in child.geoms:
            if g.contype or g.conaffinity:
                g.condim = 3  # as every contact of this engine's
        names = [b.name for b in bodies]
        groups = tuple(tuple(str(b) for b in g) for g in groups)
        for g in groups:
            if not set(g) <= set(names):
                raise ParameterError("groups", g, f"must name bodies of the model: {names}")
        km = _Model(prefix, [j.name for j in child.joints], groups)
        km.target = np.concatenate([at, q, km.values(joints)])  # refuses an unknown joint
        root.add_freejoint(name="root")
        self.spec.attach(child, frame=self.spec.worldbody.add_frame(), prefix=prefix)
        for b in names:
            self.spec.add_exclude(bodyname1="world", bodyname2=prefix + b)
        self._models.append(km)
        self._recompile()
        self.data.qpos[km.q_root : km.q_root + 7] = km.target[:7]
        self.data.qpos[km.q_joint] = km.target[7:]
        self.data.qvel[km.v_root : km.v_root + 6] = 0.0
        self.data.qvel[km.v_joint] = 0.0
        mujoco.mj_forward(self.model, self.data)
        return i

    def set_kinematic_model_target(self, index: int, position, quaternion, joints) -> None:
        """Where model ``index``'s root and joints will be after the next step."""
        km = self._models[check_index("kinematic model", index, len(self._models))]
        at, q = check_point("position", position), check_quaternion(quaternion)
        km.target = np.concatenate([at, q, km.values(joints)])

    def kinematic_model_forces(self, index: int) -> tuple[np.ndarray, list[set[int]]]:
        """(G, 3) contact force on each body group of model ``index`` over the last step [N],
        and the nodes each group touched."""
        check_index("kinematic model", index, len(self._models))
        count = sum(len(km.groups) for km in self._models)
        touched: list[set[int]] = [set() for _ in range(count)]
        forces = self._net_forces(self._group_of, count, touched)
        first = sum(len(km.groups) for km in self._models[:index])
        part = slice(first, first + len(self._models[index].groups))
        return forces[part], touched[part]


class _Model:
    """A kinematic model's names and, after each compile (:meth:`locate`), its indices."""

    def __init__(self, prefix: str, joints: list[str], groups: tuple[tuple[str, ...], ...]):
        self.prefix, self.joints, self.groups = prefix, joints, groups
        self.target = np.zeros(7 + len(joints))  # root pose, then the joints' values

    def values(self, joints) -> np.ndarray:
        """The joints' values in model order from a name -> value mapping (others: 0)."""
        out = np.zeros(len(self.joints))
        for name, value in dict(joints).items():
            if name not in self.joints:
                raise ParameterError("joint", name, f"is not one of {self.joints}")
            out[self.joints.index(name)] = check_real(f"joint {name}", value)
        return out

    def locate(self, m) -> None:
        root = m.joint(self.prefix + "root")
        self.q_root, self.v_root = int(root.qposadr[0]), int(root.dofadr[0])
        ids = [m.joint(self.prefix + j).id for j in self.joints]
        self.q_joint = m.jnt_qposadr[ids].astype(int)
        self.v_joint = m.jnt_dofadr[ids].astype(int)
        self.group_bodies = [
            np.array([m.body(self.prefix + b).id for b in g], int) for g in self.groups
        ]
