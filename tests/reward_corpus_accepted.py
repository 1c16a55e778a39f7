"""Harmless reward code the sandbox must accept: programs written the way LLMs write Isaac Gym
rewards for Eureka, REvolve and RF-Agent (TorchScript decorators and hints, number forms of
torch functions, item augmented assignment, random exploration bonuses, quaternion helpers,
star imports of ``isaacgym.torch_utils``), ported to rf_gym's contract by renaming the inputs.

``PROGRAMS`` are whole programs for real tasks: ``(id, task, code)``. ``PROBES`` are one
construct each, as body lines of a toy-task reward (``height`` scalar, ``vel`` (3,)) that
must end with ``r`` of shape ``[B]`` bound.
"""

from __future__ import annotations

PROGRAMS: list[tuple[str, str, str]] = [
    ("eureka_ant_forward", "ant-run", '''
import torch
from typing import Dict, Tuple
from isaacgym.torch_utils import *


@torch.jit.script
def compute_reward(state: Dict[str, torch.Tensor], action: torch.Tensor
                   ) -> Tuple[torch.Tensor, Dict[str, torch.Tensor]]:
    torso_quat = state["torso_quat"]
    up_vec = torch.zeros_like(state["torso_angular_velocity"])
    up_vec[:, 2] = 1.0
    up_proj = quat_rotate(torso_quat, up_vec)[:, 2]
    velocity_temp: float = 0.5
    forward_reward = torch.exp(state["forward_velocity"] * velocity_temp) - 1.0
    upright_reward = torch.where(up_proj > 0.93, torch.ones_like(up_proj), up_proj)
    action_penalty = 0.005 * torch.sum(action ** 2, dim=-1)
    total_reward = forward_reward + 0.5 * upright_reward - action_penalty
    return total_reward, {"forward": forward_reward, "upright": upright_reward,
                          "action_penalty": action_penalty}
'''),
    ("isaac_body_frame_velocity", "humanoid-run", '''
import torch
from typing import Tuple, Dict
from utils.torch_jit_utils import quat_rotate_inverse, get_euler_xyz, normalize_angle


@torch.jit.script
def compute_reward(state: Dict[str, torch.Tensor], action: torch.Tensor) -> Tuple[torch.Tensor, Dict[str, torch.Tensor]]:
    quat = state["torso_quat"]
    world_velocity = state["com_velocity"]
    local_velocity = quat_rotate_inverse(quat, world_velocity)
    roll, pitch, yaw = get_euler_xyz(quat)
    tilt = torch.abs(normalize_angle(roll)) + torch.abs(normalize_angle(pitch))
    tilt_temperature = 0.3
    posture = torch.exp(-tilt / tilt_temperature)
    speed = torch.clamp(local_velocity[:, 0], min=0.0, max=10.0)
    alive = torch.ones_like(speed) * 2.0
    alive[state["torso_height"] < 0.8] = 0.0
    effort = 0.01 * torch.sum(torch.square(action), dim=-1)
    reward = 1.25 * speed + posture + alive - effort
    return reward, {"speed": speed, "posture": posture, "alive": alive, "effort": effort}
'''),
    ("torchscript_number_forms", "cartpole-swingup", '''
import torch
import math


@torch.jit.script
def compute_reward(state: dict[str, torch.Tensor], action: torch.Tensor):
    angle_temp = 0.5
    norm = torch.exp(0.0) + torch.sqrt(4.0) * 0.0  # TorchScript's float overloads
    upright = (state["pole_angle_cos"] + 1.0) / 2.0 * norm
    centered = torch.exp(-torch.abs(state["cart_position"]) / torch.tensor(2.0))
    spin = torch.maximum(torch.abs(state["pole_angular_velocity"]) - 5.0, 0.0)
    slow = torch.exp(-spin * angle_temp) * torch.sigmoid(torch.tensor(0.0)) * 2.0
    phase = torch.atan2(state["pole_angle_sin"], 1.0) / math.pi
    reward = upright * centered * slow - 0.001 * torch.sum(action ** 2, dim=1)
    return reward, {"upright": upright, "centered": centered, "slow": slow, "phase": phase}
'''),
    ("item_augmented_assignment", "walker-walk", '''
import torch


def compute_reward(state, action):
    reward = torch.zeros_like(state["torso_height"])
    standing = state["torso_height"] > 1.1
    reward[standing] += 1.0
    reward[~standing] -= 0.5 * (1.1 - state["torso_height"][~standing])
    feet = state["feet_height"].clone()
    feet[:, 0] *= -1.0
    feet[..., 1] /= 2.0
    speed = state["forward_velocity"].clone()
    speed[speed > 2.0] = 2.0
    reward += speed
    reward[:] -= 0.001 * (action ** 2).sum(-1)
    return reward, {"speed": speed, "feet_asymmetry": feet.sum(-1)}
'''),
    ("exploration_bonus", "cheetah-run", '''
import torch


def compute_reward(state, action):
    torch.manual_seed(0)  # reseeds this program's stream only
    noise_scale = 0.01
    velocity = state["forward_velocity"]
    bonus = noise_scale * torch.rand_like(velocity)
    jitter = torch.randn(velocity.shape[0], device=velocity.device) * noise_scale
    dropout = torch.bernoulli(torch.full_like(velocity, 0.9))
    pick = torch.randint(0, 2, (velocity.shape[0],), device=velocity.device).float()
    perm = torch.randperm(velocity.shape[0])
    noise = torch.empty_like(velocity).uniform_(-noise_scale, noise_scale)
    noise += torch.zeros_like(velocity).normal_(0.0, noise_scale)
    run = torch.clamp(velocity / 10.0, 0.0, 1.0) * dropout
    reward = run + bonus + jitter * pick + noise + 0.0 * velocity[perm]
    return reward, {"run": run, "bonus": bonus}
'''),
    ("jit_annotate_lists", "reacher-easy", '''
import torch
from typing import List, Dict, Tuple, Optional


@torch.jit.script
def _distance_terms(d: torch.Tensor, scales: List[float]) -> List[torch.Tensor]:
    out = torch.jit.annotate(List[torch.Tensor], [])
    for s in scales:
        out.append(torch.exp(-d / s))
    return out


def compute_reward(state: Dict[str, torch.Tensor], action: torch.Tensor,
                   weight: Optional[float] = None) -> Tuple[torch.Tensor, Dict[str, torch.Tensor]]:
    if torch.jit.is_scripting():
        weight = 1.0
    w = 1.0 if weight is None else weight
    d = torch.linalg.norm(state["finger_to_target"], dim=-1)
    near, far = _distance_terms(d, [0.05, 0.3])
    inside = (d < state["target_size"]).float()
    reward = w * (near + 0.5 * far + inside)
    return reward, {"near": near, "far": far, "inside": inside}
'''),
    ("lie_down_quaternions", "ant-lie-down", '''
import torch
from isaacgym import torch_utils


def compute_reward(state, action):
    q = torch_utils.quat_unit(state["torso_quat"])
    flip = torch_utils.quat_from_angle_axis(torch.full_like(q[:, 0], 3.14159),
                                            torch.tensor([1.0, 0.0, 0.0]).expand(q.shape[0], 3))
    target = torch_utils.quat_mul(flip, torch.tensor([0.0, 0.0, 0.0, 1.0]).expand_as(q))
    angle = torch_utils.quat_diff_rad(q, target)
    angle_temperature = 0.5
    flipped = torch.exp(-angle / angle_temperature)
    calm = torch.exp(-torch.norm(state["torso_angular_velocity"], dim=-1))
    hold = torch.tanh(state["upside_down_steps"] / 50.0)
    reward = flipped + 0.2 * calm + hold
    return reward, {"flipped": flipped, "calm": calm, "hold": hold}
'''),
    ("patrol_with_helpers_in_scope", "ant-patrol-return", '''
def compute_reward(state, action):
    heading = torch.cat([state["torso_heading"], torch.zeros_like(state["phase"])[:, None]], -1)
    goal = torch.cat([state["direction_to_goal"], torch.zeros_like(state["phase"])[:, None]], -1)
    align = torch.sum(normalize(heading) * normalize(goal), dim=-1)
    body_goal = quat_rotate_inverse(state["torso_quat"], goal)
    sideways = torch.abs(body_goal[:, 1])
    progress = torch.exp(-state["distance_to_goal"] / 2.0)
    phase_bonus = state["phase"].float() * 0.5
    reward = progress + 0.3 * align - 0.1 * sideways + phase_bonus
    return reward, {"progress": progress, "align": align, "phase": phase_bonus}
'''),
    ("mixed_bounds_and_bitwise", "hopper-stand", '''
import torch
import torch.nn.functional as F


def compute_reward(state, action):
    height = state["torso_height_above_foot"]
    ceiling = torch.ones_like(height) * 1.2
    capped = torch.clamp(height, min=0.0, max=ceiling)
    touching = torch.bitwise_or(state["foot_touch"][:, 0] > 0, state["foot_touch"][:, 1] > 0)
    grounded = touching.float()
    upright = F.relu(state["torso_upright"])
    still = torch.exp(-torch.abs(state["forward_velocity"]) / torch.exp(torch.tensor(0.0)))
    reward = capped * upright + 0.2 * grounded + 0.2 * still
    reward -= 1e-3 * torch.sum(action.pow(2), dim=-1)
    return reward, {"height": capped, "upright": upright, "grounded": grounded}
'''),
    ("spin_with_copysign", "finger-spin", '''
import torch
import math


@torch.jit.script
def compute_reward(state: dict[str, torch.Tensor], action: torch.Tensor):
    omega = state["spinner_angular_velocity"]
    direction = torch.copysign(torch.ones_like(omega), omega)
    spin_temperature: float = 5.0
    spin = torch.tanh(torch.relu(-omega) / spin_temperature)
    touch = torch.clamp(state["fingertip_touch"].sum(-1), 0.0, 1.0)
    aim = torch.exp(-torch.norm(state["fingertip_to_spinner"], p=2, dim=-1) / 0.1)
    reward = spin + 0.1 * touch + 0.1 * aim * (direction < 0).float() * math.exp(0.0)
    return reward, {"spin": spin, "touch": touch, "aim": aim}
'''),
    ("pendulum_numbers_everywhere", "pendulum-swingup", '''
import torch
import math
from torch import Tensor


def compute_reward(state: dict, action: Tensor) -> tuple:
    cos = state["pole_angle_cos"]
    threshold = torch.cos(torch.deg2rad(torch.tensor(8.0)))
    up = (cos > threshold).float()
    shaped = (1.0 + cos) / 2.0
    velocity_temperature = torch.exp(torch.log(4.0))
    slow = torch.exp(-torch.square(state["angular_velocity"]) / velocity_temperature)
    reward = up + 0.5 * shaped * slow - 0.001 * action.square().sum(-1)
    components: dict[str, Tensor] = {"up": up, "shaped": shaped, "slow": slow}
    return reward, components
'''),
    ("park_with_size_and_empty", "cartpole-park", '''
import torch


def compute_reward(state, action):
    batch = state["cart_to_target"].shape[0]
    terms = torch.empty(torch.Size([batch, 3]))
    terms[:, 0] = torch.exp(-torch.abs(state["cart_to_target"]) / 0.25)
    terms[:, 1] = (state["pole_angle_cos"] + 1.0) / 2.0
    terms[:, 2] = torch.tanh(state["parked_steps"] / 20.0)
    weights = torch.tensor([1.0, 0.5, 1.0])
    reward = (terms * weights).sum(dim=1)
    reward[state["cart_to_target"].abs() < 0.05] *= 1.5
    return reward, {"near": terms[:, 0], "upright": terms[:, 1], "parked": terms[:, 2]}
'''),
]

PROBES: dict[str, tuple[str, ...]] = {
    "aug_mask": ("r = h.clone()", "r[h > 0] += 1.0"),
    "aug_slice": ("x = v.clone()", "x[:, 0] *= 2", "r = x.sum(-1)"),
    "aug_sub_mask": ("r = torch.zeros_like(h)", "r[h < 0] -= 0.5"),
    "aug_slice_range": ("x = v.clone()", "x[:, 1:3] /= 2.0", "r = x.sum(-1)"),
    "aug_state": ("state['height'] += 1.0", "r = state['height']"),
    "aug_dict": ("d = {'a': h}", "d['a'] *= 2", "r = d['a']"),
    "aug_list": ("l = [h]", "l[0] += 1", "r = l[0]"),
    "exp_float": ("r = h * torch.exp(0.5)",),
    "sqrt_float": ("r = h * torch.sqrt(2.0)",),
    "sin_float": ("r = h * torch.sin(0.5 * math.pi)",),
    "log_int": ("r = h + torch.log(2)",),
    "tanh_float": ("r = h + torch.tanh(0.3)",),
    "abs_float": ("r = h + torch.abs(-0.3)",),
    "maximum_float": ("r = torch.maximum(h, 0.0)",),
    "minimum_float_first": ("r = torch.minimum(1.0, h)",),
    "atan2_float": ("r = torch.atan2(h, 1.0)",),
    "clamp_float": ("r = h + torch.clamp(0.5, 0.0, 1.0)",),
    "clamp_mixed_bounds": ("r = torch.clamp(h, min=-1.0, max=torch.ones_like(h))",),
    "rand": ("r = h + 0.01 * torch.rand(h.shape[0])",),
    "rand_like": ("r = h + 0.01 * torch.rand_like(h)",),
    "randn": ("r = h + 0.01 * torch.randn(h.shape[0], device=h.device)",),
    "randn_like": ("r = h + 0.01 * torch.randn_like(h)",),
    "randint": ("r = h + torch.randint(0, 2, (h.shape[0],)).float()",),
    "randint_like": ("r = h + torch.randint_like(h, 3)",),
    "normal_scalar_std": ("r = torch.normal(h, 0.1)",),
    "normal_size": ("r = h + torch.normal(0.0, 1.0, (h.shape[0],))",),
    "bernoulli": ("r = h * torch.bernoulli(torch.full_like(h, 0.5))",),
    "multinomial": ("r = h + torch.multinomial(torch.ones(3), 2).float().sum()",),
    "randperm": ("r = h[torch.randperm(h.shape[0])]",),
    "uniform_": ("r = h + torch.zeros_like(h).uniform_(0, 1)",),
    "normal_": ("r = h + torch.empty_like(h).normal_()",),
    "bernoulli_": ("r = h * torch.zeros_like(h).bernoulli_(0.5)",),
    "manual_seed": ("torch.manual_seed(0)", "r = h + torch.rand_like(h)"),
    "empty": ("r = torch.empty(h.shape[0]).fill_(1.0)",),
    "jit_annotate": ("xs = torch.jit.annotate(List[torch.Tensor], [])", "xs.append(h)",
                     "r = xs[0]"),
    "jit_is_scripting": ("r = h if not torch.jit.is_scripting() else -h",),
    "torch_size": ("r = torch.zeros(torch.Size([h.shape[0]]))",),
    "cdist": ("r = torch.cdist(v.unsqueeze(1), v.unsqueeze(1)).reshape(-1)",),
    "isin": ("r = h * torch.isin(torch.arange(h.shape[0]), torch.tensor([0, 1])).float()",),
    "bitwise_not": ("r = torch.bitwise_not(h > 0).float()",),
    "quat_in_scope": ("q = torch.zeros(h.shape[0], 4)", "q[:, 3] = 1.0",
                      "r = quat_rotate_inverse(q, v)[:, 0]"),
    "euler_unpack": ("q = quat_unit(torch.ones(h.shape[0], 4))", "a, b, c = get_euler_xyz(q)",
                     "r = a + b + c"),
    "walrus": ("r = (y := h * 2)",),
    "lambda": ("f = lambda x: x * 2", "r = f(h)"),
    "try_except": ("try:", "    r = h", "except Exception:", "    r = -h"),
    "fstring_format": ("s = f'{float(h.mean()):.2f}'", "r = h"),
    "del_name": ("x = h", "del x", "r = h"),
    "values_attr": ("r = v.max(dim=1).values",),
    "size_unpack": ("b, d = v.shape", "r = h * d"),
    "sum_of_dict_values": ("parts = {'a': h, 'b': h}", "r = sum(parts.values())"),
    "with_no_grad": ("with torch.no_grad():", "    r = h * 2"),
    "divmod_builtin": ("q, m = divmod(7, 2)", "r = h * q"),
    "finfo_eps": ("r = h + torch.finfo(h.dtype).eps",),
    "device_type": ("r = h if h.device.type == 'cpu' else -h",),
}


def probe_code(lines: tuple[str, ...]) -> str:
    """A probe's whole program: its body lines between the toy task's inputs and ``r``."""
    return ("import torch\nimport math\nfrom typing import List\n\n"
            "def compute_reward(state, action):\n    h = state['height']\n    v = state['vel']\n"
            + "".join(f"    {line}\n" for line in lines) + "    return r, {'r': r}\n")
