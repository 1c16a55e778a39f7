"""Quaternion and rotation helpers that reward code for legged robots calls.

Reward functions written for Isaac Gym (Eureka's, REvolve's, RF-Agent's) call helpers such as
``quat_rotate_inverse(base_quat, velocity)`` from ``isaacgym.torch_utils``. rf_gym provides
them, written here in torch, under the same names and the same conventions: quaternions are
``[..., 4]`` tensors in **(x, y, z, w)** order, vectors ``[..., 3]``, angles in radians. They
are in scope in reward code, and ``from isaacgym.torch_utils import quat_mul`` (or
``utils.torch_jit_utils``) imports them too. Tasks with a free-floating body expose its
orientation in that order (``torso_quat``).
"""

from __future__ import annotations

import math

import torch

EPS = 1e-9


def normalize(x: torch.Tensor, eps: float = EPS) -> torch.Tensor:
    """``x`` divided by its norm along the last dimension."""
    return x / x.norm(p=2, dim=-1, keepdim=True).clamp(min=eps)


def quat_unit(q: torch.Tensor) -> torch.Tensor:
    """The unit quaternion of ``q``."""
    return normalize(q)


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The Hamilton product ``a * b`` (rotate by ``b``, then by ``a``)."""
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack([aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx,
                        aw * bz + ax * by - ay * bx + az * bw,
                        aw * bw - ax * bx - ay * by - az * bz], dim=-1)


def quat_conjugate(q: torch.Tensor) -> torch.Tensor:
    """The conjugate (the inverse of a unit quaternion)."""
    return torch.cat([-q[..., :3], q[..., 3:]], dim=-1)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``v`` rotated by the unit quaternion ``q`` (body frame to world frame)."""
    xyz, w = q[..., :3], q[..., 3:]
    t = 2.0 * torch.cross(xyz, v, dim=-1)
    return v + w * t + torch.cross(xyz, t, dim=-1)


def quat_rotate_inverse(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``v`` rotated by the inverse of ``q`` (world frame to body frame)."""
    return quat_rotate(quat_conjugate(q), v)


def quat_apply(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """The same as :func:`quat_rotate` (Isaac Gym's other name for it)."""
    return quat_rotate(q, v)


def quat_from_angle_axis(angle: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:
    """The rotation by ``angle`` about ``axis``."""
    half = torch.as_tensor(angle, dtype=axis.dtype).unsqueeze(-1) / 2
    return torch.cat([normalize(axis) * torch.sin(half), torch.cos(half)], dim=-1)


def get_euler_xyz(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(roll, pitch, yaw)`` of ``q``, each in ``[0, 2π)`` (Isaac Gym's convention)."""
    x, y, z, w = q.unbind(-1)
    roll = torch.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0)
    pitch = torch.asin(sin_pitch)
    yaw = torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    two_pi = 2.0 * math.pi
    return roll % two_pi, pitch % two_pi, yaw % two_pi


def quat_diff_rad(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The angle of the rotation between ``a`` and ``b``, in ``[0, π]``."""
    diff = quat_mul(a, quat_conjugate(b))
    return 2.0 * torch.asin(diff[..., :3].norm(p=2, dim=-1).clamp(max=1.0))


def copysign(a: float | torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``|a|`` with the sign of ``b``."""
    return torch.copysign(torch.as_tensor(a, dtype=b.dtype).expand_as(b), b)


def normalize_angle(x: torch.Tensor) -> torch.Tensor:
    """``x`` wrapped to ``(-π, π]``."""
    return torch.atan2(torch.sin(x), torch.cos(x))


HELPERS = {f.__name__: f for f in (
    normalize, quat_unit, quat_mul, quat_conjugate, quat_rotate, quat_rotate_inverse,
    quat_apply, quat_from_angle_axis, get_euler_xyz, quat_diff_rad, copysign, normalize_angle)}
"""Every helper, by name (what reward code sees)."""
