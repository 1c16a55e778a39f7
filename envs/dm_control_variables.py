"""State-variable tables shared by several dm-control tasks (cart-pole, walker)."""

from __future__ import annotations

from envs.spec import state_variables

CARTPOLE_VARIABLES = state_variables(
    (
        "cart_position",
        (),
        "Cart position along the rail: 0 is the centre, + is to the right "
        "(+x); the rail ends at ±1.8.",
        "m",
    ),
    ("cart_velocity", (), "Cart velocity along the rail, + is to the right (+x).", "m/s"),
    (
        "pole_angle_cos",
        (),
        "Cosine of the pole's angle from upright: 1 pointing straight up, "
        "0 horizontal, -1 hanging straight down.",
        "",
    ),
    (
        "pole_angle_sin",
        (),
        "Sine of the pole's angle from upright: > 0 when the pole leans "
        "towards +x (right), < 0 towards -x.",
        "",
    ),
    (
        "pole_angular_velocity",
        (),
        "Angular velocity of the pole; + rotates its tip towards +x (right).",
        "rad/s",
    ),
)

WALKER_VARIABLES = state_variables(
    (
        "torso_height",
        (),
        "Height of the torso above the ground (about 1.3 when standing "
        "straight; the stand task wants >= 1.2).",
        "m",
    ),
    (
        "torso_upright",
        (),
        "Cosine of the torso's tilt from vertical: 1 upright, 0 lying horizontal, -1 upside down.",
        "",
    ),
    (
        "forward_velocity",
        (),
        "Horizontal velocity of the walker's centre of mass, + is forward (+x).",
        "m/s",
    ),
    (
        "torso_angular_velocity",
        (),
        "Pitch rate of the torso (rotation in the sagittal plane).",
        "rad/s",
    ),
    ("feet_height", (2,), "Height above the ground of the [right, left] foot.", "m"),
    (
        "joint_positions",
        (6,),
        "Joint angles [right hip, right knee, right ankle, left hip, left knee, left ankle].",
        "rad",
    ),
    ("joint_velocities", (6,), "Angular velocities of the same six joints.", "rad/s"),
)
