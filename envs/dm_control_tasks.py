"""dm-control suite tasks: cartpole, pendulum, cheetah, walker, hopper, reacher, finger.

Every task here keeps dm-control's own reward as the native reward and as the per-step
fitness, so the score is the usual dm-control episode return in ``[0, 1000]`` over 1000 control
steps. Sparse rewards (1 when the task's main tolerance is fully met, else 0):

- cartpole-balance / cartpole-swingup: dm-control's own ``*_sparse`` reward, cart within
  ±0.25 m of the centre and pole cosine ≥ 0.995.
- pendulum-swingup, reacher-easy, finger-spin: the native reward is already 0/1
  (a margin-0 tolerance, or finger-spin's spin-speed test), so the sparse reward equals it.
- cheetah-run: the run tolerance with margin 0 (forward speed ≥ 10 m/s).
- walker-stand: torso height ≥ 1.2 m (the standing tolerance with margin 0) and torso
  within about 25° of vertical (upright ≥ 0.9); walker-walk adds speed ≥ 1 m/s.
- hopper-stand: the standing tolerance with margin 0 (torso 0.6-2 m above the foot).

``frames_per_candidate`` and ``ppo_defaults`` (cartpole-swingup clips PPO's ratio at 0.1 and
starts its policy's log standard deviation at 0.5,
cheetah-run discounts by 0.995) were chosen with ``benchmarks/tune_defaults.py``; the
measurements behind them are in ``CHANGELOG.md``.
"""

from __future__ import annotations

from envs._dm_instances import (
    CartpoleBalance,
    CartpoleSwingup,
    CheetahRun,
    DmControlInstance,
    FingerSpin,
    HopperStand,
    PendulumSwingup,
    ReacherEasy,
    WalkerStand,
    WalkerWalk,
)
from envs.dm_control_variables import CARTPOLE_VARIABLES, WALKER_VARIABLES
from envs.spec import StateVariable, TaskSpec, state_variables

_BATCHED = "envs.mujoco_batch.dm_tasks:"
BATCHED: dict[type[DmControlInstance], str] = {
    CartpoleBalance: _BATCHED + "CartpoleSimulator",
    CartpoleSwingup: _BATCHED + "CartpoleSimulator",
    PendulumSwingup: _BATCHED + "PendulumSimulator",
    CheetahRun: _BATCHED + "CheetahSimulator",
    WalkerStand: _BATCHED + "WalkerSimulator",
    WalkerWalk: _BATCHED + "WalkerSimulator",
    HopperStand: _BATCHED + "HopperSimulator",
    ReacherEasy: _BATCHED + "ReacherSimulator",
    FingerSpin: _BATCHED + "FingerSimulator",
}
"""The MuJoCo-backend class of each task (``envs.mujoco_batch``)."""


SPARSE_IS_NATIVE = (PendulumSwingup, ReacherEasy, FingerSpin)
"""Tasks whose native reward is already sparse (see the module docstring)."""


def _suite_spec(
    name: str,
    factory: type[DmControlInstance],
    description: str,
    dims: tuple[int, int],
    state_variables: dict[str, StateVariable],
    frames_per_candidate: int,
    tags: tuple[str, ...],
    ppo_defaults: dict[str, float] | None = None,
) -> TaskSpec:
    """A dm-control suite task: native reward as fitness, return over 1000 steps as score."""
    return TaskSpec(
        name=name,
        description=description,
        action_dim=dims[0],
        observation_dim=dims[1],
        state_variables=state_variables,
        episode_length=1000,
        score_reduction="sum",
        score_range=(0.0, 1000.0),
        factory=factory,
        frames_per_candidate=frames_per_candidate,
        ppo_defaults=ppo_defaults or {},
        batched=BATCHED[factory],
        sparse_is_native=factory in SPARSE_IS_NATIVE,
        source="dm_control",
        tags=tags,
    )


SPECS: tuple[TaskSpec, ...] = (
    _suite_spec(
        "cartpole-balance",
        CartpoleBalance,
        "A pole is hinged to a cart that slides along a 3.6 m rail; the action is the force on "
        "the cart. The episode starts with the pole nearly upright and the cart near the "
        "centre. Keep the pole balanced upright with the cart close to the centre of the "
        "rail for the whole episode, using little force and without the pole swinging.",
        (1, 5),
        CARTPOLE_VARIABLES,
        100_000,
        ("classic",),
    ),
    _suite_spec(
        "cartpole-swingup",
        CartpoleSwingup,
        "A pole is hinged to a cart that slides along a 3.6 m rail; the action is the force on "
        "the cart. The pole starts hanging straight down. Swing it up by moving the cart back "
        "and forth, then keep it balanced upright with the cart near the centre of the rail, "
        "steadily and with little force, for as much of the episode as possible.",
        (1, 5),
        CARTPOLE_VARIABLES,
        600_000,
        ("classic",),
        {"clip_epsilon": 0.1, "init_log_std": 0.5},
    ),
    _suite_spec(
        "pendulum-swingup",
        PendulumSwingup,
        "A pendulum hangs from a hinge; the action is a torque at the hinge, too weak to lift "
        "the pendulum directly, so it must pump energy by swinging back and forth. Starting "
        "from a random angle, bring the pendulum to point straight up (within 8 degrees of "
        "vertical) and hold it there for as much of the episode as possible.",
        (1, 3),
        state_variables(
            (
                "pole_angle_cos",
                (),
                "Cosine of the pole's angle from upright: 1 pointing "
                "straight up, -1 hanging straight down.",
                "",
            ),
            (
                "pole_angle_sin",
                (),
                "Sine of the pole's angle from upright: > 0 when it leans "
                "towards +x, < 0 towards -x.",
                "",
            ),
            (
                "angular_velocity",
                (),
                "Angular velocity of the pole; + rotates its tip towards +x when upright.",
                "rad/s",
            ),
        ),
        200_000,
        ("classic",),
    ),
    _suite_spec(
        "cheetah-run",
        CheetahRun,
        "A planar two-legged 'half cheetah' (a torso with a back and a front leg of three "
        "joints each) moves in the vertical x-z plane; actions are torques at the six "
        "joints. Run forward (+x) as fast as possible; the task counts full marks at a "
        "forward speed of 10 m/s or more and nothing when standing still.",
        (6, 17),
        state_variables(
            (
                "forward_velocity",
                (),
                "Forward velocity of the torso subtree's centre of mass, + is forward (+x).",
                "m/s",
            ),
            ("torso_height", (), "Height of the torso above the ground (about 0.6 at rest).", "m"),
            (
                "torso_pitch",
                (),
                "Pitch of the torso from level, unwrapped: + tips the head "
                "down; |pitch| > pi/2 means the cheetah is flipping over.",
                "rad",
            ),
            (
                "torso_angular_velocity",
                (),
                "Pitch rate of the torso; + tips the head down.",
                "rad/s",
            ),
            (
                "joint_positions",
                (6,),
                "Joint angles [back thigh, back shin, back foot, front "
                "thigh, front shin, front foot].",
                "rad",
            ),
            ("joint_velocities", (6,), "Angular velocities of the same six joints.", "rad/s"),
        ),
        700_000,
        ("locomotion",),
        {"gamma": 0.995},
    ),
    _suite_spec(
        "walker-stand",
        WalkerStand,
        "A planar two-legged walker (a torso and two legs with hip, knee and ankle joints) "
        "starts in a random pose, usually fallen; actions are torques at the six joints. "
        "Get up and stand tall and upright, with the torso at least 1.2 m high, and stay "
        "standing still for the rest of the episode.",
        (6, 24),
        WALKER_VARIABLES,
        200_000,
        ("locomotion",),
    ),
    _suite_spec(
        "walker-walk",
        WalkerWalk,
        "A planar two-legged walker (a torso and two legs with hip, knee and ankle joints) "
        "starts in a random pose, usually fallen; actions are torques at the six joints. Get "
        "up and walk forward (+x) at 1 m/s or faster while keeping the torso upright and at "
        "least 1.2 m high, for as much of the episode as possible.",
        (6, 24),
        WALKER_VARIABLES,
        600_000,
        ("locomotion",),
    ),
    _suite_spec(
        "hopper-stand",
        HopperStand,
        "A planar one-legged hopper (torso, thigh, calf and foot with waist, hip, knee and "
        "ankle joints) starts in a random pose; actions are torques at the four joints. "
        "Stand up and balance with the torso held high above the foot (between 0.6 and 2 m "
        "above it), using small torques, for as much of the episode as possible.",
        (4, 15),
        state_variables(
            ("torso_height", (), "Height of the torso above the ground.", "m"),
            (
                "torso_height_above_foot",
                (),
                "Height of the torso's centre of mass above the "
                "foot's centre of mass; the task wants it between 0.6 and 2.",
                "m",
            ),
            (
                "torso_upright",
                (),
                "Cosine of the torso's tilt from vertical: 1 upright, 0 "
                "horizontal, -1 upside down.",
                "",
            ),
            (
                "forward_velocity",
                (),
                "Horizontal velocity of the hopper's centre of mass, + is forward (+x).",
                "m/s",
            ),
            ("foot_height", (), "Height of the foot's centre of mass above the ground.", "m"),
            (
                "foot_touch",
                (2,),
                "log(1 + contact force in N) at the [toe, heel]; 0 when the foot is in the air.",
                "",
            ),
            ("joint_positions", (4,), "Joint angles [waist, hip, knee, ankle].", "rad"),
            ("joint_velocities", (4,), "Angular velocities of the same four joints.", "rad/s"),
        ),
        300_000,
        ("locomotion",),
    ),
    _suite_spec(
        "reacher-easy",
        ReacherEasy,
        "A two-link planar arm (shoulder and wrist joints) moves in a horizontal plane; "
        "actions are torques at the two joints. A target appears at a random place within "
        "reach each episode. Move the fingertip onto the target and keep it there for as "
        "much of the episode as possible.",
        (2, 6),
        state_variables(
            (
                "finger_to_target",
                (2,),
                "Vector from the fingertip to the target centre in "
                "the arm's plane (target minus fingertip, [x, y]).",
                "m",
            ),
            ("distance_to_target", (), "Distance from the fingertip to the target centre.", "m"),
            (
                "target_size",
                (),
                "Touch radius: the fingertip touches the target when "
                "distance_to_target <= target_size (target radius plus fingertip radius).",
                "m",
            ),
            (
                "joint_positions",
                (2,),
                "Joint angles [shoulder (unbounded, not wrapped), wrist].",
                "rad",
            ),
            ("joint_velocities", (2,), "Angular velocities [shoulder, wrist].", "rad/s"),
        ),
        200_000,
        ("manipulation",),
    ),
    _suite_spec(
        "finger-spin",
        FingerSpin,
        "A two-link planar finger (proximal and distal joints) can push a free body (the "
        "spinner) that turns on a hinge next to it; actions are torques at the finger's two "
        "joints. Make the spinner rotate fast in the negative direction of its hinge "
        "(spinner angular velocity of -15 rad/s or below) by flicking or rubbing it, and "
        "keep it spinning for as much of the episode as possible.",
        (2, 9),
        state_variables(
            (
                "spinner_angular_velocity",
                (),
                "Angular velocity of the spinner about its hinge; "
                "the task wants it <= -15 (spinning in the negative direction).",
                "rad/s",
            ),
            (
                "spinner_tip_position",
                (2,),
                "Position [x, z] of a marker on the spinner's tip "
                "relative to the spinner's hinge (it circles as the spinner turns).",
                "m",
            ),
            (
                "fingertip_to_spinner",
                (2,),
                "Vector [x, z] from the fingertip to the spinner's hinge (hinge minus fingertip).",
                "m",
            ),
            (
                "fingertip_touch",
                (2,),
                "log(1 + contact force in N) at the fingertip's [top, "
                "bottom] touch sensors; 0 without contact.",
                "",
            ),
            ("joint_positions", (2,), "Finger joint angles [proximal, distal].", "rad"),
            (
                "joint_velocities",
                (2,),
                "Finger joint angular velocities [proximal, distal].",
                "rad/s",
            ),
        ),
        200_000,
        ("manipulation",),
    ),
)
