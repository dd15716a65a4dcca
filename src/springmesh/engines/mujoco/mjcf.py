"""A springmesh scene as MJCF: the material in MuJoCo's own elements, as text.

Used by the ``mujoco`` engine (which compiles it) and by ``springmesh export … --out x.xml``
(a standalone model, or one to attach to a robot's). No MuJoCo import here: it writes text.

The realization (see docs/mujoco.md):

- node i: body ``node_i`` with a sphere geom (mass m, so MuJoCo's inertia 2/5 m r^2 is
  PhysX's) and a site ``node_i`` at its centre. Free nodes translate on three slide joints
  (linear drag as their damping, m * drag); a Configurable Joint node that rotates adds
  three hinges ``node_i_rx``, ``_rz``, ``_ry`` (angular drag, I * drag). Fixed nodes are
  static bodies (no joint). Gravity is cancelled per body (``gravcomp="1"``) where the
  material's nodes feel none.
- link j (nodes a, b), Spring Joint: a spatial tendon ``link_j`` with the link's k and c.
  axial: between the two centres, ``springlength`` the rest length. unity: from a's centre to
  a site ``link_j`` on b where a's centre started (the auto-configured anchors, coincident
  at the start), ``springlength="lo hi"`` Unity's [min - tolerance, max + tolerance]: a
  tendon spring with a dead band is exactly the range spring of ``springmesh.links``. Its
  damper is a second tendon on the same sites, ``link_j_damper``, with no dead band: from
  MuJoCo 4.1 a banded tendon's own damper is off in the band and, outside it, smoothly
  capped at twice the spring's force and left out of the implicit integrator (measured:
  c v x / sqrt(1 + x^2), x = 2 k e / (c |v|)); the node of the dead-band test, c / m =
  10^4 /s, then rebounded at 1.3 m/s and blew up. On a tendon of its own the damper is
  implicit and acts at full strength on 4.0 and 4.1 alike; the engine switches it off in
  the band per substep (an exported model's acts everywhere).
- link j, Configurable Joint: the linear drive is a zero-length spatial tendon ``link_j``
  from a's centre to a site ``link_j`` on b where a's centre started (1/2 k |e|^2 on the
  anchor error e, the site turning with b); the soft limit a second one, ``link_j_limit``,
  with a dead band [0, L]; the angular drive three fixed tendons ``link_j_rx`` … on the
  difference of the two nodes' hinge angles (the rotation vector to first order).
- Links between two fixed nodes are left out (they can never act), as in PhysX.
- Mesh colliders never meet each other: node geoms have contype 1 / conaffinity 2, every
  other geom 3 / 3 (MuJoCo collides a pair iff ct1 & ca2 or ct2 & ca1).
- Objects: ``object_k`` bodies with a free joint and a box or sphere geom; the ground: a plane
  geom ``ground``. Friction: MuJoCo takes the larger of the two geoms' values (PhysX, as
  Unity, their mean).
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from springmesh import links
from springmesh.engines.mujoco import Options
from springmesh.scene import Box, RigidObject, Scene, Sphere

NODE_CONTACT = 'contype="1" conaffinity="2"'
OTHER_CONTACT = 'contype="3" conaffinity="3"'
# A model put beside the material (a gripper's own): its collision geoms meet the nodes
# (1 / 2) and the other geoms (3 / 3), never each other (robosuite's 2F-85 base sits 19 mm
# inside its own knuckles).
MODEL_CONTYPE, MODEL_CONAFFINITY = 2, 1
# The suffix of a Unity Spring Joint's damper tendon (see the module's docstring).
DAMPER_TENDON = "_damper"
HINGES = (("x", "1 0 0"), ("z", "0 0 1"), ("y", "0 1 0"))  # a rotating node's, in order


def contact_params(s: Options) -> tuple[list[float], list[float]]:
    """Every contact's solref and solimp, as MuJoCo reads them."""
    d = s.contact_impedance
    return [s.contact_timeconst, s.contact_dampratio], [min(0.9, d), d, 0.001, 0.5, 2.0]


def model_contacts(spec, options: Options | None = None) -> None:
    """Every collision geom of ``spec`` (a ``mujoco.MjSpec`` of a model to put beside the
    material) on the model's contact type (MODEL_CONTYPE), with the material's solref and
    solimp; visual geoms (contype and conaffinity 0) stay as they are."""
    solref, solimp = contact_params(options or Options())
    for g in spec.geoms:
        if g.contype or g.conaffinity:
            g.contype, g.conaffinity = MODEL_CONTYPE, MODEL_CONAFFINITY
            g.solref, g.solimp = solref, solimp


def contact_xml(s: Options) -> str:
    solref, solimp = contact_params(s)
    return f'solref="{_v(solref)}" solimp="{_v(solimp)}"'


def _f(x) -> str:
    """One number as MJCF text (repr-exact)."""
    return repr(float(x))


def _v(a) -> str:
    """Numbers as MJCF text: repr-exact floats, space-separated."""
    return " ".join(repr(float(x)) for x in np.ravel(a))


def rotating(scene: Scene) -> bool:
    """Whether the free nodes rotate: Configurable Joints whose rotation is not frozen (a
    Spring Joint's law holds its nodes' rotation, as in ``links``)."""
    mat = scene.material
    return mat.joint == "configurable" and not mat.freeze_rotation


def built_links(scene: Scene) -> np.ndarray:
    """Indices of the links realised: the scene's acting links (not between two fixed nodes)."""
    return scene.acting_links()


def object_xml(k: int, o: RigidObject, position: np.ndarray, contact: str) -> str:
    if isinstance(o, Box):
        shape = f'type="box" size="{_v(o.half_size)}"'
    else:
        assert isinstance(o, Sphere)
        shape = f'type="sphere" size="{_f(o.radius)}"'
    return (
        f'<body name="object_{k}" pos="{_v(position)}" quat="{_v(o.quaternion)}">'
        f'<freejoint name="object_{k}"/>'
        f'<geom name="object_{k}" {shape} mass="{_f(o.mass)}" friction="{_f(o.friction)} 0 0" '
        f'condim="3" {contact} {OTHER_CONTACT}/></body>'
    )


def scene_xml(
    scene: Scene,
    options: Options | None = None,
    *,
    model_name: str = "springmesh",
    with_objects: bool = True,
    with_ground: bool = True,
    with_option: bool = True,
) -> str:
    """The scene as a standalone MJCF model (text); without <option> (``with_option``) it
    takes its host model's when attached."""
    s = options or Options()
    top, mat = scene.topology, scene.material
    fixed = scene.fixed
    dt = scene.dt
    contact = contact_xml(s)
    radius = mat.radius(top)
    m = mat.node_mass
    inertia = links.sphere_inertia(m, radius)
    turn = rotating(scene)
    with_collider = np.ones(top.n_nodes, bool) if mat.colliders == "all" else top.layer == 0
    model = links.model(top, mat)  # every coefficient, resolved once
    k, c = model.k, model.c
    built = built_links(scene)
    a_of, b_of = top.links[:, 0], top.links[:, 1]
    pos = top.positions
    # Sites on node b where a's centre started: the unity Spring Joint's and every
    # Configurable Joint's anchor, one per link.
    anchored = mat.joint == "configurable" or mat.spring_model == "unity"
    anchors: dict[int, list[int]] = {}
    if anchored:
        for j in built:
            anchors.setdefault(int(b_of[j]), []).append(int(j))

    option = (
        f'<option timestep="{_f(dt / s.substeps)}" gravity="0 0 {_f(-scene.gravity)}" '
        f'integrator="{s.integrator}" solver="{s.solver}" iterations="{s.iterations}" '
        f'tolerance="{_f(s.tolerance)}" cone="{s.cone}" '
        f'noslip_iterations="{s.noslip_iterations}" '
        f'noslip_tolerance="{_f(s.noslip_tolerance)}" impratio="{_f(s.impratio)}"/>'
    )
    out = [
        f"<mujoco model={quoteattr(model_name)}>",
        '<compiler angle="radian" autolimits="true" fusestatic="false"/>',
        *([option] if with_option else []),
        "<default>",
        f'<default class="node"><geom type="sphere" size="{_f(radius)}" mass="{_f(m)}" '
        f'friction="{_f(mat.friction)} 0 0" condim="3" {contact} {NODE_CONTACT}/>'
        f'<joint type="slide" damping="{_f(m * mat.linear_drag)}"/>'
        '<site size="0.01" group="3"/></default>',
        "</default>",
        "<worldbody>",
    ]
    if with_ground and scene.ground is not None:
        g = scene.ground
        out.append(
            f'<geom name="ground" type="plane" size="0 0 1" pos="0 0 {_f(g.height)}" '
            f'friction="{_f(g.friction)} 0 0" condim="3" {contact} {OTHER_CONTACT}/>'
        )
    hinge = f'type="hinge" damping="{_f(inertia * mat.angular_drag)}"'
    for i in range(top.n_nodes):  # the text of every node: a loop over elements MJCF forces
        body = [f'<body name="node_{i}" childclass="node" pos="{_v(pos[i])}"']
        if not mat.node_gravity and not fixed[i]:
            body.append(' gravcomp="1"')
        body.append(">")
        if not fixed[i]:
            body.append('<joint axis="1 0 0"/><joint axis="0 1 0"/><joint axis="0 0 1"/>')
            if turn:
                # Order x, z, y: the hinges lock where the middle one reaches 90 deg; with z
                # in the middle that is a 90 deg twist in the sheet's plane, while bending
                # about any horizontal axis by up to 90 deg keeps it below 30 deg.
                for axis, v in HINGES:
                    body.append(f'<joint name="node_{i}_r{axis}" {hinge} axis="{v}"/>')
        if with_collider[i]:
            body.append("<geom/>")
        else:  # mass without a collider
            body.append(f'<inertial pos="0 0 0" mass="{_f(m)}" diaginertia="{_v([inertia] * 3)}"/>')
        body.append(f'<site name="node_{i}"/>')
        for j in anchors.get(i, ()):
            body.append(f'<site name="link_{j}" pos="{_v(pos[a_of[j]] - pos[i])}"/>')
        body.append("</body>")
        out.append("".join(body))
    objects = [(o, scene.object_position(i)) for i, o in enumerate(scene.objects)]
    for kk, (o, p) in enumerate(objects if with_objects else []):
        out.append(object_xml(kk, o, p, contact))
    out.append("</worldbody>")

    if mat.joint == "spring":
        out.append("<tendon>")
        if mat.spring_model == "axial":
            for j in built:
                out.append(
                    f'<spatial group="3" name="link_{j}" stiffness="{_f(k[j])}" '
                    f'damping="{_f(c[j])}" '
                    f'springlength="{_f(model.lo[j])}"><site site="node_{a_of[j]}"/>'
                    f'<site site="node_{b_of[j]}"/></spatial>'
                )
        else:
            for j in built:
                out.append(
                    f'<spatial group="3" name="link_{j}" stiffness="{_f(k[j])}" damping="0" '
                    f'springlength="{_f(model.lo[j])} {_f(model.hi[j])}">'
                    f'<site site="node_{a_of[j]}"/>'
                    f'<site site="link_{j}"/></spatial>'
                )
            # The damper on a tendon of its own, with no dead band (the module's docstring).
            for j in built:
                out.append(
                    f'<spatial group="3" name="link_{j}{DAMPER_TENDON}" stiffness="0" '
                    f'damping="{_f(c[j])}">'
                    f'<site site="node_{a_of[j]}"/><site site="link_{j}"/></spatial>'
                )
        out.append("</tendon>")
    else:
        ks, cs = model.ks, model.cs
        out.append("<tendon>")
        for j in built:  # the linear drive: a zero-length spring on the anchor error
            out.append(
                f'<spatial group="3" name="link_{j}" stiffness="{_f(k[j])}" '
                f'damping="{_f(c[j])}" '
                f'springlength="0"><site site="node_{a_of[j]}"/><site site="link_{j}"/>'
                "</spatial>"
            )
        limit, k_limit = model.limit, model.kl
        for j in built:  # the soft linear limit, as a spring on |e| beyond the limit
            out.append(
                f'<spatial group="3" name="link_{j}_limit" '
                f'stiffness="{_f(k_limit[j])}" '
                f'springlength="0 {_f(limit)}"><site site="node_{a_of[j]}"/>'
                f'<site site="link_{j}"/></spatial>'
            )
        if turn:  # the angular drive: per axis, the difference of the two nodes' angles
            for j in built:
                for axis, _ in HINGES:
                    ends = [
                        f'<joint joint="node_{n}_r{axis}" coef="{sign}"/>'
                        for n, sign in ((a_of[j], 1), (b_of[j], -1))
                        if not fixed[n]
                    ]
                    out.append(
                        f'<fixed group="3" name="link_{j}_r{axis}" stiffness="{_f(ks)}" '
                        f'damping="{_f(cs)}" springlength="0">{"".join(ends)}</fixed>'
                    )
        out.append("</tendon>")
    out.append("</mujoco>")
    return "\n".join(out) + "\n"


def attach(
    spec,
    scene: Scene,
    position=(0.0, 0.0, 0.0),
    quaternion=(1.0, 0.0, 0.0, 0.0),
    prefix: str = "material/",
    options: Options | None = None,
    carry_option: bool = True,
):
    """Put the material of ``scene`` into an existing model: ``spec`` (a ``mujoco.MjSpec``,
    e.g. ``MjSpec.from_file("robot.xml")``) gets its nodes, links and objects at ``position``
    and ``quaternion`` (w, x, y, z) in the world, every name prefixed (``material/node_120``).
    The scene's ground is left out (the model has its own floor). Returns ``spec``.

    ``carry_option``: the material's springs are explicit and its dampers stiff, so the host
    takes the time step and integrator they need (``needed_option``), with a warning naming
    both when they differ from the host's: a host at MuJoCo's defaults (Euler, 2 ms) blew up
    at 0.044 s and reset silently. False: the host's <option> is kept as it is."""
    import warnings

    import mujoco

    if carry_option:
        timestep, integrator = needed_option(scene, options)
        host_step, host_integrator = spec.option.timestep, spec.option.integrator
        changes = []
        if host_step > timestep * (1 + 1e-12):
            spec.option.timestep = timestep
            changes.append(f"timestep {host_step:g} -> {timestep:g} s")
        if host_integrator not in _IMPLICIT_DAMPERS:
            spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
            changes.append(f"integrator {_integrator_name(host_integrator)} -> {integrator}")
        if changes:
            warnings.warn(
                "mjcf.attach set the host model's " + ", ".join(changes) + ": the material "
                "needs them (carry_option=False keeps the host's)",
                stacklevel=2,
            )
    child = mujoco.MjSpec.from_string(
        scene_xml(scene, options, with_ground=False, with_option=False)
    )
    frame = spec.worldbody.add_frame(pos=list(position), quat=list(quaternion))
    spec.attach(child, frame=frame, prefix=prefix)
    return spec


def needed_option(scene: Scene, options: Options | None = None) -> tuple[float, str]:
    """The time step (the scene's dt over the substeps) and the integrator (one that treats
    the dampers implicitly) under which the material behaves as in the engine."""
    s = options or Options()
    integrator = s.integrator if s.integrator in ("implicitfast", "implicit") else "implicitfast"
    return scene.dt / s.substeps, integrator


# MuJoCo's integrators that treat every damper implicitly (mjtIntegrator values).
_IMPLICIT_DAMPERS = (2, 3)  # mjINT_IMPLICIT, mjINT_IMPLICITFAST


def _integrator_name(value) -> str:
    return {0: "Euler", 1: "RK4", 2: "implicit", 3: "implicitfast"}.get(int(value), str(value))
