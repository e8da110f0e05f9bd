"""The Panda's kinematics in NumPy, batched: forward kinematics, the site Jacobian and
inverse kinematics of many targets at once.

MuJoCo's own kinematics (``mj_kinematics``, ``mj_jacSite``) work on one posture per
call, so the joint path of an episode (tens of postures) or of a batch of episodes
(thousands) would cost one Python round trip per posture and iteration. The chain here
is read off the compiled model (body offsets and orientations, the site's frame, the
joint ranges; every arm joint is a hinge about its body's z axis at the body origin),
so it is MuJoCo's chain to rounding (tests compare them), and every array operation
works on postures of any batch shape ``...``.

Inverse kinematics is damped least squares with a null-space pull towards a rest
posture. Every target is solved on its own (no warm start from a neighbour), so a
batch solves in the same arithmetic as one target and an episode's result does not
depend on the batch it ran in; `Chain.path_ik` still gets a smooth joint path along
a segment by starting its points from, and pulling them towards, the joint-space
blend of the segment's end postures. The errors are weighted: height over horizontal
position, both far over orientation. A position the arm reaches only with the gripper
tilted (the far corners of the paper task's box: out of reach with the gripper
pointing down) is reached with the gripper tilted rather than missed, so the height
of a planar task holds over the whole box; a position out of reach altogether would
be missed horizontally before it is missed in height.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .panda_model import ARM

__all__ = ["Chain", "ARM"]

# error weights (m, m, m, m/rad x3): height over horizontal position over orientation
_WEIGHTS = np.array([1.0, 1.0, 4.0, 0.02, 0.02, 0.02])
_WAYPOINT_ITERATIONS = 25  # from home to a waypoint (positions converge in 15)
_PATH_ITERATIONS = 6  # from the joint-space blend of a segment's ends to its points
_LAM = 0.01  # damping of the least squares (weighted units)
_MAX_STEP = 0.25  # rad per iteration, the largest joint change (keeps far starts sane)
_LIMIT_MARGIN = 0.02  # rad kept from every joint limit


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@dataclass(frozen=True)
class Chain:
    """The arm's kinematic chain, from the compiled model."""

    base_pos: np.ndarray  # 3: world position of the first joint's parent
    base_rot: np.ndarray  # 3 x 3
    offsets: np.ndarray  # 7 x 3: each joint body's position in its parent
    rotations: np.ndarray  # 7 x 3 x 3: and orientation
    site_pos: np.ndarray  # 3: the gripper site in the last body
    site_rot: np.ndarray  # 3 x 3
    lower: np.ndarray  # 7: joint limits (rad)
    upper: np.ndarray
    steps: np.ndarray = field(init=False)  # 7 x 3 x 2: offsets and joint axes, per body

    def __post_init__(self) -> None:
        object.__setattr__(self, "steps", np.stack([self.offsets, self.rotations[..., 2]],
                                                   axis=-1))

    @classmethod
    def from_model(cls, model: Any, site: str = "end_effector") -> Chain:
        import mujoco

        bodies = [int(model.jnt_bodyid[j]) for j in range(ARM)]
        for j, b in enumerate(bodies):
            if (model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE
                    or not np.allclose(model.jnt_axis[j], [0, 0, 1])
                    or not np.allclose(model.jnt_pos[j], 0)
                    or (j and model.body_parentid[b] != bodies[j - 1])):
                raise ValueError("the Panda model's arm is not a chain of z hinges at the "
                                 "body origins")
        # the fixed bodies between the world and the first joint
        base_pos, base_rot = np.zeros(3), np.eye(3)
        chain, b = [], int(model.body_parentid[bodies[0]])
        while b:
            chain.append(b)
            b = int(model.body_parentid[b])
        for b in reversed(chain):
            base_pos = base_pos + base_rot @ model.body_pos[b]
            base_rot = base_rot @ _quat_to_mat(model.body_quat[b])
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if model.site_bodyid[sid] != bodies[-1]:
            raise ValueError(f"site {site!r} is not on the last arm body")
        return cls(base_pos, base_rot, model.body_pos[bodies].copy(),
                   np.stack([_quat_to_mat(model.body_quat[b]) for b in bodies]),
                   model.site_pos[sid].copy(), _quat_to_mat(model.site_quat[sid]),
                   model.jnt_range[:ARM, 0].copy(), model.jnt_range[:ARM, 1].copy())

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(site position ``... x 3``, site orientation ``... x 3 x 3``, joint axes
        ``... x 7 x 3``, joint origins ``... x 7 x 3``) of postures ``... x 7``."""
        c, s = np.cos(q)[..., None], np.sin(q)[..., None]  # ... x 7 x 1
        r0, r1, r2 = (self.rotations[..., k] for k in range(3))  # 7 x 3 each
        # each body's rotation in its parent, joint turned: rotations[i] @ Rz(q_i)
        local = np.stack([c * r0 + s * r1, c * r1 - s * r0,
                          np.broadcast_to(r2, (*c.shape[:-1], 3))], axis=-1)
        R = np.broadcast_to(self.base_rot, (*q.shape[:-1], 3, 3))
        p = np.broadcast_to(self.base_pos, (*q.shape[:-1], 3))
        axes, origins = [], []
        for i in range(ARM):
            step = R @ self.steps[i]  # ... x 3 x 2: the offset and the joint axis, in world
            p = p + step[..., 0]
            axes.append(step[..., 1])
            origins.append(p)
            R = R @ local[..., i, :, :]
        return (p + R @ self.site_pos, R @ self.site_rot, np.stack(axes, axis=-2),
                np.stack(origins, axis=-2))

    def site(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Site position and orientation of postures ``... x 7``."""
        pos, rot, _, _ = self.frames(q)
        return pos, rot

    def jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(site position, orientation, Jacobian ``... x 6 x 7``: linear rows, then
        angular)."""
        pos, rot, axes, origins = self.frames(q)
        lin = _cross(axes, pos[..., None, :] - origins)
        return pos, rot, np.concatenate([lin, axes], axis=-1).swapaxes(-1, -2)

    def ik(self, target: np.ndarray, rot: np.ndarray, rest: np.ndarray,
           iterations: int, posture_gain: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Postures ``... x 7`` putting the site at ``target`` (``... x 3``) with
        orientation ``rot`` (3 x 3, or ``... x 3 x 3``): ``iterations`` damped
        least-squares steps from ``rest`` (7, or ``... x 7``), pulled towards it in the
        null space of the task; and the error ``... x 6`` left (position, then
        orientation). Each posture is computed from its own target and rest alone, so
        results do not depend on what else is in the batch."""
        shape = target.shape[:-1]
        rest = np.broadcast_to(rest, (*shape, ARM))
        q = np.array(rest)
        lo, hi = self.lower + _LIMIT_MARGIN, self.upper - _LIMIT_MARGIN
        damp, tiny = _LAM**2 * np.eye(6), 1e-8 * np.eye(6)
        for _ in range(iterations):
            pos, R, J = self.jacobian(q)
            err = _error(target, pos, R, rot)
            Jw = _WEIGHTS[:, None] * J
            JwT = Jw.swapaxes(-1, -2)
            JJ = Jw @ JwT
            # the task step (damped) and the posture step projected on the null space
            # (barely damped: a damped projector would let the pull leak into the task)
            v0 = posture_gain * (rest - q)
            task = JwT @ np.linalg.solve(JJ + damp, (_WEIGHTS * err)[..., None])
            back = JwT @ np.linalg.solve(JJ + tiny, Jw @ v0[..., None])
            dq = v0 + (task - back)[..., 0]
            over = np.abs(dq).max(axis=-1, keepdims=True) / _MAX_STEP
            q = np.clip(q + dq / np.maximum(over, 1.0), lo, hi)
        pos, R = self.site(q)
        return q, _error(target, pos, R, rot)

    def path_ik(self, points: np.ndarray, sigma: np.ndarray, rot: np.ndarray,
                home: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint postures along straight segments: ``points`` (``... x (S + 1) x 3``) are
        the start (reached by ``home``) and S waypoints, ``sigma`` (K, from 0 to 1) the
        fractions of each segment to solve at. Returns postures ``... x S x K x 7``, the
        site positions they reach ``... x S x K x 3`` and the waypoints' errors
        ``... x S x 6``.

        Each waypoint is solved from ``home`` and pulled towards it, so its posture
        depends on the waypoint alone. A segment's points then start from, and are
        pulled towards, the joint-space blend of its end postures, aiming at the line
        between the positions those reach with the orientation turning evenly between
        theirs: the end postures are fixed points, so the joint path is continuous
        through every waypoint (also one the gripper reaches only tilted, or not at all)
        and smooth in ``sigma``, and few iterations suffice (they start close)."""
        ends, err = self.ik(points[..., 1:, :], rot, home, _WAYPOINT_ITERATIONS)
        q_ends = np.concatenate([np.broadcast_to(home, (*ends.shape[:-2], 1, ARM)), ends],
                                axis=-2)
        pos, R = self.site(q_ends)
        a, b = q_ends[..., :-1, None, :], q_ends[..., 1:, None, :]
        p0, p1 = pos[..., :-1, None, :], pos[..., 1:, None, :]
        s = sigma[:, None]
        turn = _log_rotation(R[..., :-1, :, :].swapaxes(-1, -2) @ R[..., 1:, :, :])
        rots = R[..., :-1, None, :, :] @ _exp_rotation(turn[..., None, :] * s)
        q, _ = self.ik(p0 + s * (p1 - p0), rots, a + s * (b - a), _PATH_ITERATIONS)
        reached, _ = self.site(q)
        return q, reached, err


def _log_rotation(R: np.ndarray) -> np.ndarray:
    """Rotation vectors ``... x 3`` of rotation matrices (angles below pi)."""
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    vee = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                    R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    sin = np.sin(angle)
    scale = np.where(sin > 1e-8, angle / (2.0 * np.where(sin > 1e-8, sin, 1.0)), 0.5)
    return scale[..., None] * vee


def _exp_rotation(v: np.ndarray) -> np.ndarray:
    """Rotation matrices ``... x 3 x 3`` of rotation vectors (Rodrigues)."""
    angle = np.linalg.norm(v, axis=-1)
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    a = np.where(small, 1.0, np.sin(safe) / safe)
    b = np.where(small, 0.5, (1.0 - np.cos(safe)) / safe**2)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = np.zeros_like(x)
    K = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(*v.shape[:-1], 3, 3)
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` along the last axis (np.cross costs more than the arithmetic)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _error(target: np.ndarray, pos: np.ndarray, R: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Position error and orientation error (half the sum of the axes' cross products,
    the rotation vector for small angles) towards ``target`` and ``rot``."""
    M = R @ rot.swapaxes(-1, -2)
    e_rot = 0.5 * np.stack([M[..., 1, 2] - M[..., 2, 1], M[..., 2, 0] - M[..., 0, 2],
                            M[..., 0, 1] - M[..., 1, 0]], axis=-1)
    return np.concatenate([target - pos, e_rot], axis=-1)
