"""A graph network as a learnable physics engine (``dynamics=gn``).

Sanchez-Gonzalez, Heess, Springenberg, Merel, Riedmiller, Hadsell & Battaglia (2018), "Graph networks
as learnable physics engines for inference and control": a system of bodies and joints is a graph,
and one encode-process-decode graph network (Battaglia et al. 2018's GN block: edge, node and global
updates) predicts its next state.

**The graph**, built from the env's own MjModel (any gymnasium MujocoEnv, no per-env wiring):

- nodes: the bodies, the world body included (it is what the root joints attach to). Static features:
  mass and diagonal inertia. Dynamic features, from the state by forward kinematics: position (x, y
  centred on the bodies' mean: the floor is the same everywhere, and where it is not, a joint limit
  says so on an edge), orientation quaternion, and the linear and angular velocity of the body frame
  in world coordinates (what ``mj_kinematics`` and ``mj_objectVelocity(mjOBJ_XBODY)`` give);
- edges: one per joint, parent body -> child body (a body with 3 joints, HalfCheetah's torso, has 3
  edges from the world). Static features: joint type (one-hot), axis, anchor, the child's offset in
  its parent, range (and whether it is limited), damping, armature, stiffness, frictionloss. Dynamic
  features: the joint's own qpos and qvel (padded to a free joint's 7 and 6) and the controls acting
  on it: sum of ``gear * ctrl`` over the actuators whose transmission is this joint
  (``actuator_trnid``). A root slide that is horizontal and unlimited has its position masked (the
  dynamics cannot depend on where along the floor the body is);
- the global: the env step's duration, gravity, the medium's density and viscosity (Swimmer), and
  ``gear * ctrl`` of actuators that do not act on a joint (tendons, sites).

Forward kinematics and velocities are recomputed in torch from the state on every call (the
``mj_kinematics`` recursion: bodies in tree order, batched over rows), so a planner's thousands of
candidate states cost one batched pass per body and never a MuJoCo call; tests check it against
MuJoCo.

**The state and what is predicted.** The model plans on the simulator state x = (qpos, qvel), as
``dynamics=residual`` does, so every model of the k-step benchmark (scripts/bench/dynamics_kstep.py)
is judged in the same coordinates, and the planning loop's recorded observations are that state
where the observation is (qpos, qvel) or (qpos without its leading root coordinates, qvel), which is
HalfCheetah, Hopper, Walker2d and Swimmer's default (the dropped root x is filled with the reset value:
the masked features above make the model blind to it) and InvertedPendulum's. The network predicts
per joint, as an edge output, the change of that joint's coordinates in its tangent space (hinge,
slide: dq; ball: a rotation vector; free: dx and a rotation vector) and of its velocities, decoded
exactly as ``mj_integratePos`` does; the global output is the reward (PETS' learned reward head).

- inputs (node, edge, global features) standardised per feature over the training rows; targets
  per joint and coordinate;
- Gaussian noise on the input state while training (``dynamics.noise_std``, in units of each
  coordinate's spread in the data), with the target the true next state relative to the noisy input,
  so the model learns to pull a drifted rollout back (the paper's remedy for rollout drift);
- trained by squared error with a held-out split and early stopping, as :mod:`lfd.dynamics.learned`;
- batched: B graphs of one topology are (B, nodes, features) tensors, messages summed with
  ``index_add_`` along the node axis; invariant to the order of nodes and edges.

It is deterministic: ``rollout_batch`` rolls each candidate once and repeats it over particles.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from lfd.dynamics.base import Dynamics, env_identity
from lfd.dynamics.learned import Standardiser, fit_with_early_stopping
from lfd.errors import LfdError, one_of

FREE, BALL, SLIDE, HINGE = 0, 1, 2, 3  # mjtJoint
QPOS_WIDTH = {FREE: 7, BALL: 4, SLIDE: 1, HINGE: 1}
DOF_WIDTH = {FREE: 6, BALL: 3, SLIDE: 1, HINGE: 1}


# ------------------------------------------------------------------------------------ quaternions
def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    w1, x1, y1, z1 = a.unbind(-1)
    w2, x2, y2, z2 = b.unbind(-1)
    return torch.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], -1)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """v rotated by the unit quaternion q (w, x, y, z)."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * torch.cross(u, v.expand_as(u), dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def quat_exp(v: torch.Tensor) -> torch.Tensor:
    """The unit quaternion of rotation vector v (mju_quatIntegrate's axis-angle)."""
    angle = v.norm(dim=-1, keepdim=True)
    scale = torch.where(angle > 1e-8, torch.sin(angle / 2) / angle.clamp_min(1e-8), 0.5 - angle ** 2 / 48)
    return torch.cat([torch.cos(angle / 2), v * scale], -1)


def quat_log(q: torch.Tensor) -> torch.Tensor:
    """The rotation vector of unit quaternion q, the shorter way round (mju_quat2Vel)."""
    q = torch.where(q[..., :1] < 0, -q, q)
    sin = q[..., 1:].norm(dim=-1, keepdim=True)
    angle = 2 * torch.atan2(sin, q[..., :1])
    return q[..., 1:] * torch.where(sin > 1e-8, angle / sin.clamp_min(1e-8), 2.0 / q[..., :1].clamp_min(1e-8))


def quat_conj(q: torch.Tensor) -> torch.Tensor:
    return torch.cat([q[..., :1], -q[..., 1:]], -1)


# ----------------------------------------------------------------------------------- the graph
class MujocoGraph:
    """The graph of one MjModel: topology, static features, and torch forward kinematics."""

    def __init__(self, model, frame_skip: int):
        m = model
        self.nbody, self.njnt, self.nq, self.nv = m.nbody, m.njnt, m.nq, m.nv
        self.parent = [int(p) for p in m.body_parentid]
        self.joint_type = [int(t) for t in m.jnt_type]
        self.joint_body = [int(b) for b in m.jnt_bodyid]
        self.qadr = [int(a) for a in m.jnt_qposadr]
        self.dadr = [int(a) for a in m.jnt_dofadr]
        self.senders = torch.tensor([self.parent[b] for b in self.joint_body], dtype=torch.long)
        self.receivers = torch.tensor(self.joint_body, dtype=torch.long)
        self.qwidth = max(QPOS_WIDTH[t] for t in self.joint_type)
        self.dwidth = max(DOF_WIDTH[t] for t in self.joint_type)
        t = lambda a: torch.as_tensor(np.asarray(a, dtype=np.float64), dtype=torch.float64)  # noqa: E731
        self.body_pos, self.body_quat = t(m.body_pos), t(m.body_quat)
        self.jnt_axis, self.jnt_pos, self.qpos0 = t(m.jnt_axis), t(m.jnt_pos), t(m.qpos0)
        self.static_nodes = torch.cat([t(m.body_mass)[:, None], t(m.body_inertia)], -1).float()
        onehot = F.one_hot(torch.as_tensor(self.joint_type, dtype=torch.long), 4).double()
        dof = torch.as_tensor(self.dadr, dtype=torch.long)
        limited = t(m.jnt_limited)[:, None]
        self.static_edges = torch.cat([onehot, self.jnt_axis, self.jnt_pos, self.body_pos[self.receivers],
                                       t(m.jnt_range) * limited, limited, t(m.dof_damping)[dof, None],
                                       t(m.dof_armature)[dof, None], t(m.jnt_stiffness)[:, None],
                                       t(m.dof_frictionloss)[dof, None]], -1).float()
        # The floor is translation-invariant: the position of a root slide that is horizontal and
        # unlimited (HalfCheetah's rootx, Swimmer's x and y) and a free joint's x, y say nothing.
        mask = torch.ones(self.njnt, self.qwidth)
        for j, kind in enumerate(self.joint_type):
            root = self.parent[self.joint_body[j]] == 0
            if kind == SLIDE and root and not m.jnt_limited[j] and abs(m.jnt_axis[j][2]) < 1e-9:
                mask[j, 0] = 0.0
            if kind == FREE:
                mask[j, :2] = 0.0
        self.qpos_mask = mask
        # Controls: an actuator on a joint is that edge's input; any other is the global's.
        self.nu = m.nu
        self.control_map = torch.zeros(m.nu, self.njnt)  # ctrl (B, nu) @ map -> per-joint gear * ctrl
        other = []
        for a in range(m.nu):
            if int(m.actuator_trntype[a]) == 0:  # mjTRN_JOINT
                self.control_map[a, int(m.actuator_trnid[a, 0])] += float(m.actuator_gear[a, 0])
            else:
                other.append(a)
        self.other_controls = torch.as_tensor(other, dtype=torch.long)
        self.other_gear = torch.as_tensor(m.actuator_gear[other, 0], dtype=torch.float32)
        self.actuated = (self.control_map.abs().sum(0) > 0).float()[:, None]
        self.static_global = torch.tensor([m.opt.timestep * frame_skip, *m.opt.gravity, m.opt.density,
                                           m.opt.viscosity], dtype=torch.float32)
        self.node_size = self.static_nodes.shape[1] + 13  # + xpos, xquat, linear, angular velocity
        self.edge_size = self.static_edges.shape[1] + self.qwidth + self.dwidth + 2  # + gear*ctrl, actuated
        self.global_size = len(self.static_global) + len(other)
        self.out_size = 2 * self.dwidth  # per joint: tangent position change, velocity change

    # ------------------------------------------------------------------------- kinematics
    def kinematics(self, qpos: torch.Tensor, qvel: torch.Tensor):
        """Per body, world frame: xpos, xquat, linear velocity of the body frame, angular velocity;
        each (B, nbody, 3 or 4). MuJoCo's mj_kinematics recursion, and the sum of the joints' twists."""
        rows, dtype = qpos.shape[0], qpos.dtype
        zero3 = qpos.new_zeros(rows, 3)
        xpos, xquat = [zero3], [torch.tensor([1.0, 0, 0, 0], dtype=dtype).expand(rows, 4)]
        lin, ang = [zero3], [zero3]
        joints_of = {b: [j for j in range(self.njnt) if self.joint_body[j] == b] for b in range(self.nbody)}
        cast = lambda a: a.to(dtype)  # noqa: E731
        for b in range(1, self.nbody):
            p, joints = self.parent[b], joints_of[b]
            if joints and self.joint_type[joints[0]] == FREE:
                q, d = self.qadr[joints[0]], self.dadr[joints[0]]
                pos, quat = qpos[:, q:q + 3], F.normalize(qpos[:, q + 3:q + 7], dim=-1)
                xpos.append(pos)
                xquat.append(quat)
                lin.append(qvel[:, d:d + 3])
                ang.append(quat_rotate(quat, qvel[:, d + 3:d + 6]))
                continue
            pos = xpos[p] + quat_rotate(xquat[p], cast(self.body_pos[b]))
            quat = quat_mul(xquat[p], cast(self.body_quat[b]).expand(rows, 4))
            twists = []  # (kind, world axis or local dofs, anchor, joint index)
            for j in joints:
                kind, q, d = self.joint_type[j], self.qadr[j], self.dadr[j]
                axis = quat_rotate(quat, cast(self.jnt_axis[j]))
                anchor = pos + quat_rotate(quat, cast(self.jnt_pos[j]))
                if kind == SLIDE:
                    pos = pos + axis * (qpos[:, q:q + 1] - self.qpos0[q].to(dtype))
                    twists.append((SLIDE, axis * qvel[:, d:d + 1], anchor))
                    continue
                if kind == HINGE:
                    local = quat_exp(cast(self.jnt_axis[j]) * (qpos[:, q:q + 1] - self.qpos0[q].to(dtype)))
                    twists.append((HINGE, axis * qvel[:, d:d + 1], anchor))
                else:  # ball: its angular velocity is in the body's (final) frame
                    local = F.normalize(qpos[:, q:q + 4], dim=-1)
                    twists.append((BALL, qvel[:, d:d + 3], anchor))
                quat = quat_mul(quat, local)
                pos = anchor - quat_rotate(quat, cast(self.jnt_pos[j]))
            quat = F.normalize(quat, dim=-1)
            w = ang[p]
            v = lin[p] + torch.cross(ang[p], pos - xpos[p], dim=-1)
            for kind, twist, anchor in twists:
                if kind == SLIDE:
                    v = v + twist
                    continue
                omega = quat_rotate(quat, twist) if kind == BALL else twist
                w = w + omega
                v = v + torch.cross(omega, pos - anchor, dim=-1)
            xpos.append(pos)
            xquat.append(quat)
            lin.append(v)
            ang.append(w)
        return tuple(torch.stack(x, 1) for x in (xpos, xquat, lin, ang))

    # ------------------------------------------------------------------------- features
    def features(self, qpos: torch.Tensor, qvel: torch.Tensor, ctrl: torch.Tensor,
                 body_mass: torch.Tensor | None = None):
        """(nodes (B, nbody, F_n), edges (B, njnt, F_e), global (B, F_g)) for states and controls.
        ``body_mass`` (B, nbody): each row's body masses in place of the model's (rows from copies of
        the system that differ in mass, e.g. under dynamics randomisation)."""
        rows = qpos.shape[0]
        xpos, xquat, lin, ang = self.kinematics(qpos.double(), qvel.double())
        # the bodies' xy relative to their mean: where the system stands on the floor says nothing of how it moves;
        # the world body stays at 0 (centred too, it would carry -mean: the absolute position, back again)
        if self.nbody > 1:
            xy = torch.cat([xpos[:, :1, :2], xpos[:, 1:, :2] - xpos[:, 1:, :2].mean(1, keepdim=True)], 1)
            xpos = torch.cat([xy, xpos[..., 2:]], -1)
        static = self.static_nodes.expand(rows, -1, -1)
        if body_mass is not None:
            static = torch.cat([body_mass.float()[..., None], static[..., 1:]], -1)
        nodes = torch.cat([static, xpos.float(), xquat.float(), lin.float(), ang.float()], -1)
        jq = qpos.new_zeros(rows, self.njnt, self.qwidth)
        jv = qvel.new_zeros(rows, self.njnt, self.dwidth)
        for j, kind in enumerate(self.joint_type):
            q, d = self.qadr[j], self.dadr[j]
            jq[:, j, :QPOS_WIDTH[kind]] = qpos[:, q:q + QPOS_WIDTH[kind]]
            jv[:, j, :DOF_WIDTH[kind]] = qvel[:, d:d + DOF_WIDTH[kind]]
        ctrl = ctrl.float()
        force = (ctrl @ self.control_map)[..., None]
        edges = torch.cat([self.static_edges.expand(rows, -1, -1), jq.float() * self.qpos_mask, jv.float(), force,
                           self.actuated.expand(rows, -1, -1)], -1)
        glob = torch.cat([self.static_global.expand(rows, -1), ctrl[:, self.other_controls] * self.other_gear], -1)
        return nodes, edges, glob

    # ------------------------------------------------------------------ tangent coordinates
    def difference(self, qpos: torch.Tensor, qvel: torch.Tensor, qpos_next: torch.Tensor, qvel_next: torch.Tensor):
        """Per joint, (B, njnt, 2 * dwidth): the tangent change of its coordinates, then of its
        velocities (mj_differentiatePos's, joint by joint), zero-padded."""
        out = qpos.new_zeros(qpos.shape[0], self.njnt, self.out_size)
        for j, kind in enumerate(self.joint_type):
            q, d, n = self.qadr[j], self.dadr[j], DOF_WIDTH[kind]
            if kind in (SLIDE, HINGE):
                dq = qpos_next[:, q:q + 1] - qpos[:, q:q + 1]
            else:
                r = q + 3 if kind == FREE else q
                rot = quat_log(quat_mul(quat_conj(F.normalize(qpos[:, r:r + 4], dim=-1)),
                                        F.normalize(qpos_next[:, r:r + 4], dim=-1)))
                dq = torch.cat([qpos_next[:, q:q + 3] - qpos[:, q:q + 3], rot], -1) if kind == FREE else rot
            out[:, j, :n] = dq
            out[:, j, self.dwidth:self.dwidth + n] = qvel_next[:, d:d + n] - qvel[:, d:d + n]
        return out

    def integrate(self, qpos: torch.Tensor, qvel: torch.Tensor, delta: torch.Tensor):
        """The next (qpos, qvel) from per-joint tangent changes ``delta`` (mj_integratePos's, joint by joint)."""
        pieces_q, pieces_v = [None] * self.njnt, [None] * self.njnt
        for j, kind in enumerate(self.joint_type):
            q, d, n = self.qadr[j], self.dadr[j], DOF_WIDTH[kind]
            dq = delta[:, j, :n]
            if kind in (SLIDE, HINGE):
                pieces_q[j] = qpos[:, q:q + 1] + dq
            elif kind == BALL:
                pieces_q[j] = F.normalize(quat_mul(qpos[:, q:q + 4], quat_exp(dq)), dim=-1)
            else:
                pieces_q[j] = torch.cat([qpos[:, q:q + 3] + dq[:, :3],
                                         F.normalize(quat_mul(qpos[:, q + 3:q + 7], quat_exp(dq[:, 3:])), dim=-1)], -1)
            pieces_v[j] = qvel[:, d:d + n] + delta[:, j, self.dwidth:self.dwidth + n]
        # joints are laid out in qpos / qvel in joint order (MuJoCo's qposadr, dofadr increase with the id)
        return torch.cat(pieces_q, -1), torch.cat(pieces_v, -1)

    def perturb(self, qpos: torch.Tensor, qvel: torch.Tensor, qpos_std: torch.Tensor, qvel_std: torch.Tensor,
                scale: float, generator: torch.Generator | None):
        """The state with Gaussian noise of ``scale`` times each coordinate's spread (quaternion
        coordinates are left as they are: noise there would leave the unit sphere)."""
        noise_q = torch.randn(qpos.shape, generator=generator, dtype=qpos.dtype) * qpos_std * scale
        for j, kind in enumerate(self.joint_type):
            if kind in (BALL, FREE):
                r = self.qadr[j] + (3 if kind == FREE else 0)
                noise_q[:, r:r + 4] = 0.0
            # a masked coordinate is invisible to the model: noise on it would only be noise in its target
            width = QPOS_WIDTH[kind] if kind in (SLIDE, HINGE) else 3 if kind == FREE else 0
            noise_q[:, self.qadr[j]:self.qadr[j] + width] *= self.qpos_mask[j, :width].double()
        noise_v = torch.randn(qvel.shape, generator=generator, dtype=qvel.dtype) * qvel_std * scale
        return qpos + noise_q, qvel + noise_v


# ------------------------------------------------------------------------------ the network
def mlp(inputs: int, hidden: int, layers: int, outputs: int, norm: bool) -> torch.nn.Sequential:
    """``layers`` hidden SiLU layers; a LayerNorm on the output of latent (not decoder) MLPs."""
    sizes = [inputs] + [hidden] * layers
    modules: list[torch.nn.Module] = []
    for a, b in zip(sizes, sizes[1:]):
        modules += [torch.nn.Linear(a, b), torch.nn.SiLU()]
    modules.append(torch.nn.Linear(sizes[-1], outputs))
    if norm:
        modules.append(torch.nn.LayerNorm(outputs))
    return torch.nn.Sequential(*modules)


class GraphNetwork(torch.nn.Module):
    """Encode-process-decode: encoders to a latent per node, edge and graph; ``steps`` GN blocks
    (edge update from its sender, receiver and the global; node update from the sums of its incoming
    and outgoing edges; global update from the means), each residual; edge and global decoders."""

    def __init__(self, node_in: int, edge_in: int, global_in: int, edge_out: int, global_out: int,
                 latent: int, hidden: int, layers: int, steps: int):
        super().__init__()
        self.encode_node = mlp(node_in, hidden, layers, latent, True)
        self.encode_edge = mlp(edge_in, hidden, layers, latent, True)
        self.encode_global = mlp(global_in, hidden, layers, latent, True)
        self.edge_fns = torch.nn.ModuleList(mlp(4 * latent, hidden, layers, latent, True) for _ in range(steps))
        self.node_fns = torch.nn.ModuleList(mlp(4 * latent, hidden, layers, latent, True) for _ in range(steps))
        self.global_fns = torch.nn.ModuleList(mlp(3 * latent, hidden, layers, latent, True) for _ in range(steps))
        self.decode_edge = mlp(4 * latent, hidden, layers, edge_out, False)
        self.decode_global = mlp(latent, hidden, layers, global_out, False)

    def forward(self, nodes, edges, glob, senders, receivers):
        """nodes (B, N, F_n), edges (B, E, F_e), glob (B, F_g); senders, receivers (E,) node indices.
        Returns edge outputs (B, E, edge_out) and global outputs (B, global_out)."""
        v, e, g = self.encode_node(nodes), self.encode_edge(edges), self.encode_global(glob)
        n_nodes = v.shape[1]
        for edge_fn, node_fn, global_fn in zip(self.edge_fns, self.node_fns, self.global_fns):
            e = e + edge_fn(torch.cat([e, v[:, senders], v[:, receivers], g[:, None].expand_as(e)], -1))
            incoming = v.new_zeros(v.shape[0], n_nodes, e.shape[-1]).index_add_(1, receivers, e)
            outgoing = v.new_zeros(v.shape[0], n_nodes, e.shape[-1]).index_add_(1, senders, e)
            v = v + node_fn(torch.cat([v, incoming, outgoing, g[:, None].expand_as(v)], -1))
            g = g + global_fn(torch.cat([g, v.mean(1), e.mean(1)], -1))
        out = self.decode_edge(torch.cat([e, v[:, senders], v[:, receivers], g[:, None].expand_as(e)], -1))
        return out, self.decode_global(g)


def _fit_norm(norm: Standardiser, data: torch.Tensor) -> None:
    """Standardise per feature; a feature constant in the data (a static one) is only centred, so a
    model whose parameter changes later (heavier bodies) sees the change in its own units."""
    norm.fit(data)
    norm.std = torch.where(norm.std <= 1e-6, torch.ones_like(norm.std), norm.std)


# ------------------------------------------------------------------------------ the model
def observation_skip(env, env_id: str, model) -> int:
    """How many leading qpos coordinates the env's observation leaves out: its observation must be
    (qpos[skip:], qvel) (checked on a fresh env from the spec, so the env acted in is not reset)."""
    import gymnasium as gym

    unwrapped = env.unwrapped
    probe = gym.make(unwrapped.spec) if unwrapped.spec is not None else None
    if probe is None:
        raise LfdError(f"dynamics=gn: {env_id} has no spec to check its observation against its state")
    obs, _ = probe.reset(seed=0)
    data = probe.unwrapped.data
    for skip in range(min(3, model.nq) + 1):
        state = np.concatenate([data.qpos[skip:], data.qvel])
        if np.shape(obs) == state.shape and np.allclose(obs, state, atol=1e-6):
            probe.close()
            return skip
    probe.close()
    raise LfdError(f"dynamics=gn plans on the simulator state (qpos, qvel) and learns it from the observation: "
                   f"{env_id}'s observation is not that state (InvertedPendulum, HalfCheetah, Hopper, Walker2d "
                   "and Swimmer's are)")


MASSES = ("env", "nominal")  # dynamics.masses: what the nodes' masses are (GNDynamicsConfig)


class GraphNetworkDynamics(Dynamics):
    """The graph network model; see the module docstring."""

    learned = True

    def __init__(self, cfg, env):
        from lfd.dynamics import _is_mujoco_env

        unwrapped = env.unwrapped
        self.env_id, self.env_kwargs = env_identity(env, type(unwrapped).__name__)
        if not _is_mujoco_env(unwrapped):
            raise LfdError(f"dynamics=gn builds its graph from a MuJoCo model: {self.env_id} is not a gymnasium "
                           "MuJoCo env (InvertedPendulum-v5, HalfCheetah-v5, Swimmer-v5, ...)")
        m = unwrapped.model
        if m.na:
            raise LfdError(f"dynamics=gn: {self.env_id} has actuator activations (na={m.na}), which it does not model")
        self.cfg = cfg
        self.graph = MujocoGraph(m, int(unwrapped.frame_skip))
        self.skip = observation_skip(env, self.env_id, m)
        self.fill = torch.as_tensor(unwrapped.init_qpos[:self.skip], dtype=torch.float64)
        self.nq, self.nv = m.nq, m.nv
        self.state_size = m.nq - self.skip + m.nv
        self.tangent_size = self.state_size if m.nq == m.nv else 2 * m.nv - self.skip
        self.position_size = m.nv - self.skip
        self.state_names = "(qpos, qvel)" if not self.skip else f"(qpos[{self.skip}:], qvel)"
        self.action_size = int(env.action_space.shape[0])
        self.action_low = np.asarray(env.action_space.low, dtype=np.float64)
        self.action_high = np.asarray(env.action_space.high, dtype=np.float64)
        self.dt = float(unwrapped.dt)
        g = self.graph
        self.net = GraphNetwork(g.node_size, g.edge_size, g.global_size, g.out_size, 1, cfg.latent, cfg.hidden,
                                cfg.layers, cfg.message_steps)
        self.node_norm, self.edge_norm, self.global_norm = (Standardiser(g.node_size), Standardiser(g.edge_size),
                                                            Standardiser(g.global_size))
        self.target_mean = torch.zeros(g.njnt, g.out_size)
        self.target_std = torch.ones(g.njnt, g.out_size)
        self.reward_norm = Standardiser(1)
        self.qpos_std, self.qvel_std = torch.ones(m.nq, dtype=torch.float64), torch.ones(m.nv, dtype=torch.float64)
        self.fitted = False
        if cfg.masses not in MASSES:
            raise one_of("dynamics.masses", cfg.masses, MASSES)
        # the body masses predictions use (1, nbody) when a call gives none; None: the graph's, as built
        self.assumed_mass: torch.Tensor | None = None

    # ------------------------------------------------------------------------ the Dynamics seam
    def read_state(self, env, obs) -> np.ndarray:
        return np.asarray(obs, dtype=np.float64).reshape(-1)

    def physical_parameters(self, env) -> np.ndarray | None:
        """The body masses of ``env``'s MjModel now (dynamics.masses=env): under randomisation=dynamics
        the episode's sampled ones, which the randomiser writes into the model; None with masses=nominal."""
        if self.cfg.masses == "nominal":
            return None
        return np.array(env.unwrapped.model.body_mass, dtype=np.float32)

    def assume(self, params: np.ndarray) -> None:
        self.assumed_mass = torch.as_tensor(np.asarray(params), dtype=torch.float32).reshape(1, self.graph.nbody)

    def default_setpoint(self) -> np.ndarray:
        raise LfdError("dynamics=gn is a learned model: it has no setpoint; give algo.setpoint= (and "
                       "algo.state_weights=) for a quadratic cost, or plan with algo=pets")

    @torch.no_grad()
    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = self.predict_mean(torch.as_tensor(x)[None], torch.as_tensor(self.clip_action(u))[None])
        return out[0, :-1].double().numpy()

    def linearise(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Jacobians of the prediction by autograd (the kinematics are torch too)."""
        xs, us = torch.as_tensor(x, dtype=torch.float64), torch.as_tensor(u, dtype=torch.float64)
        a, b = torch.autograd.functional.jacobian(lambda s, v: self.predict_mean(s[None], v[None])[0, :-1], (xs, us))
        return a.double().numpy(), b.double().numpy()

    # ---------------------------------------------------------------------------- predictions
    def split(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(qpos, qvel), float64, from planning states (the left-out root coordinates filled in)."""
        states = states.double()
        qpos = states[:, :self.nq - self.skip]
        if self.skip:
            qpos = torch.cat([self.fill.expand(len(states), -1), qpos], -1)
        return qpos, states[:, self.nq - self.skip:]

    def join(self, qpos: torch.Tensor, qvel: torch.Tensor) -> torch.Tensor:
        return torch.cat([qpos[:, self.skip:], qvel], -1)

    def forward(self, qpos: torch.Tensor, qvel: torch.Tensor, actions: torch.Tensor,
                body_mass: torch.Tensor | None = None):
        """Normalised per-joint changes (B, njnt, out) and normalised reward (B, 1); ``body_mass`` (B, nbody)
        each row's masses (None: those :meth:`assume` was given, else the graph's own)."""
        g = self.graph
        if body_mass is None and self.assumed_mass is not None:
            body_mass = self.assumed_mass.expand(len(qpos), -1)
        nodes, edges, glob = g.features(qpos, qvel, actions, body_mass)
        return self.net(self.node_norm(nodes), self.edge_norm(edges), self.global_norm(glob), g.senders, g.receivers)

    def predict_mean(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(s', r) for rows of planning states and env-unit actions: (B, state + 1), the state's dtype."""
        qpos, qvel = self.split(states)
        delta, reward = self.forward(qpos, qvel, actions)
        delta = (delta * self.target_std + self.target_mean).double()
        qpos_next, qvel_next = self.graph.integrate(qpos, qvel, delta)
        reward = reward * self.reward_norm.std + self.reward_norm.mean
        return torch.cat([self.join(qpos_next, qvel_next), reward.double()], -1).to(states.dtype)

    def predict(self, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        with torch.no_grad():
            out = self.predict_mean(torch.as_tensor(states, dtype=torch.float64),
                                    torch.as_tensor(self.clip_action(actions), dtype=torch.float64))
        return out[:, :-1].numpy(), out[:, -1].numpy()

    @torch.no_grad()
    def rollout_batch(self, x0: np.ndarray, plans: torch.Tensor, particles: int,
                      generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Every candidate plan (C, T, m) from x0: states (C, P, T + 1, n), learned rewards (C, P, T).
        Deterministic: each candidate is rolled out once and its particles are copies."""
        candidates, steps, _ = plans.shape
        state = torch.as_tensor(x0, dtype=torch.float64).expand(candidates, -1)
        low, high = torch.as_tensor(self.action_low), torch.as_tensor(self.action_high)
        states, rewards = [state], []
        for t in range(steps):
            out = self.predict_mean(state, torch.maximum(torch.minimum(plans[:, t].double(), high), low))
            state = out[:, :-1]
            states.append(state)
            rewards.append(out[:, -1])
        states = torch.stack(states, 1).float()
        rewards = torch.stack(rewards, 1).float()
        return states[:, None].expand(-1, particles, -1, -1), rewards[:, None].expand(-1, particles, -1)

    # ------------------------------------------------------------------------------- training
    def fit(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray,
            generator: torch.Generator | None = None, params: np.ndarray | None = None) -> dict:
        """Train on all transitions (squared error on normalised per-joint changes and reward, held-out
        early stopping, noisy inputs); returns train and held-out MSE (normalised units).
        ``params`` (rows, nbody): the body masses each transition was made with, for data from copies of
        the system that differ in mass (Sanchez-Gonzalez et al. train across such systems, so that the
        mass inputs mean something; `lfd train` passes the masses each transition had, see
        :meth:`physical_parameters`); None: every row has the env's masses as built. Predictions then use
        the masses :meth:`assume` was given, else those of the env the model is built on."""
        cfg, g = self.cfg, self.graph
        qpos, qvel = self.split(torch.as_tensor(np.asarray(obs), dtype=torch.float64))
        qpos_next, qvel_next = self.split(torch.as_tensor(np.asarray(next_obs), dtype=torch.float64))
        u = torch.as_tensor(self.clip_action(np.asarray(actions, dtype=np.float64)), dtype=torch.float64)
        r = torch.as_tensor(np.asarray(rewards, dtype=np.float64), dtype=torch.float32)[:, None]
        rows = len(qpos)
        mass = (self.graph.static_nodes[:, 0].expand(rows, -1) if params is None
                else torch.as_tensor(np.asarray(params), dtype=torch.float32))
        if mass.shape != (rows, self.graph.nbody):
            raise LfdError(f"dynamics=gn: the body masses must be (rows, bodies) = ({rows}, {self.graph.nbody}), "
                           f"got {tuple(mass.shape)}")
        held = int(round(cfg.holdout_fraction * rows)) if rows >= 10 else 0
        order = torch.randperm(rows, generator=generator)
        val, train = order[:held], order[held:]
        self.qpos_std = qpos[train].std(0).clamp_min(1e-6) if len(train) > 1 else torch.ones(self.nq, dtype=torch.float64)
        self.qvel_std = qvel[train].std(0).clamp_min(1e-6) if len(train) > 1 else torch.ones(self.nv, dtype=torch.float64)
        with torch.no_grad():
            nodes, edges, glob = g.features(qpos[train], qvel[train], u[train], mass[train])
            _fit_norm(self.node_norm, nodes.reshape(-1, g.node_size))
            _fit_norm(self.edge_norm, edges.reshape(-1, g.edge_size))
            _fit_norm(self.global_norm, glob)
            delta = g.difference(qpos, qvel, qpos_next, qvel_next).float()
            self.target_mean = delta[train].mean(0)
            spread = delta[train].std(0) if len(train) > 1 else torch.ones_like(self.target_mean)
            self.target_std = torch.where(spread > 1e-8, spread, torch.ones_like(spread))
            self.reward_norm.fit(r[train])
        optimiser = torch.optim.Adam(self.net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        data = (qpos, qvel, u, qpos_next, qvel_next, r, mass)

        def run_epoch():
            shuffled = train[torch.randperm(len(train), generator=generator)]
            self.net.train()
            for start in range(0, len(shuffled), cfg.batch_size):
                loss = self._loss(*(d[shuffled[start:start + cfg.batch_size]] for d in data), generator=generator)
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()

        epochs, _ = fit_with_early_stopping(self.net, cfg.epochs, cfg.patience, run_epoch,
                                            (lambda: self._error(data, val)) if held else None,
                                            improvement=cfg.improvement)
        self.fitted = True
        metrics = {"model_train_mse": self._error(data, train), "model_epochs": epochs, "model_rows": rows}
        if held:
            metrics["model_val_mse"] = self._error(data, val)
        return metrics

    def _loss(self, qpos, qvel, u, qpos_next, qvel_next, r, mass, generator=None, noise: bool = True) -> torch.Tensor:
        g = self.graph
        if noise and self.cfg.noise_std > 0:
            qpos, qvel = g.perturb(qpos, qvel, self.qpos_std, self.qvel_std, self.cfg.noise_std, generator)
        target = (g.difference(qpos, qvel, qpos_next, qvel_next).float() - self.target_mean) / self.target_std
        delta, reward = self.forward(qpos, qvel, u, mass)
        mask = torch.zeros(g.njnt, g.out_size)  # only each joint's real coordinates count
        for j, kind in enumerate(g.joint_type):
            mask[j, :DOF_WIDTH[kind]] = 1.0
            mask[j, g.dwidth:g.dwidth + DOF_WIDTH[kind]] = 1.0
        state_error = (((delta - target) ** 2) * mask).sum((1, 2)) / mask.sum()
        reward_error = ((reward - self.reward_norm(r)) ** 2)[:, 0]
        return (state_error + reward_error / mask.sum()).mean()

    @torch.no_grad()
    def _error(self, data, rows: torch.Tensor) -> float:
        self.net.eval()
        total = 0.0
        for start in range(0, len(rows), 1024):
            index = rows[start:start + 1024]
            total += float(self._loss(*(d[index] for d in data), noise=False)) * len(index)
        return total / max(len(rows), 1)

    # ----------------------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict:
        """The network and its normalisers; the graph and its static features are rebuilt from the env."""
        return {"net": {k: v.clone() for k, v in self.net.state_dict().items()},
                "node_norm": self.node_norm.state_dict(), "edge_norm": self.edge_norm.state_dict(),
                "global_norm": self.global_norm.state_dict(), "reward_norm": self.reward_norm.state_dict(),
                "target_mean": self.target_mean.clone(), "target_std": self.target_std.clone(),
                "qpos_std": self.qpos_std.clone(), "qvel_std": self.qvel_std.clone(),
                "fitted": torch.tensor(self.fitted)}

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        for name in ("node_norm", "edge_norm", "global_norm", "reward_norm"):
            getattr(self, name).load_state_dict(state[name])
        self.target_mean, self.target_std = state["target_mean"].float(), state["target_std"].float()
        self.qpos_std, self.qvel_std = state["qpos_std"].double(), state["qvel_std"].double()
        self.fitted = bool(state["fitted"])

    def describe(self) -> str:
        g, cfg = self.graph, self.cfg
        return (f"graph network ({g.nbody} bodies, {g.njnt} joints; {cfg.message_steps} message-passing steps, "
                f"latent {cfg.latent}, MLPs {cfg.layers}x{cfg.hidden})")
