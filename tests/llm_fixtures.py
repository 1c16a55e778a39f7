"""The toy task, tree and requests the LLM designer's and the prompts' tests share."""

from __future__ import annotations

from envs.spec import StateVariable, TaskSpec
from rf_gym.designers import DesignRequest
from rf_gym.search.profiles import PROFILES
from rf_gym.search.tree import Node, SearchTree

try:  # tests/ as a package, or on sys.path (pytest's default rootdir-less import mode)
    from tests import fake_llm_server as fake
except ImportError:
    import fake_llm_server as fake


def _no_simulator():
    raise RuntimeError("the test task has no simulator")


TASK = TaskSpec(
    name="toy-cartpole",
    description="Swing the pole up from hanging down and balance it upright, keeping the "
                "cart near the centre of the rail.",
    action_dim=1,
    observation_dim=5,
    state_variables={
        "cart_position": StateVariable("cart_position", (), "cart position on the rail", "m"),
        "pole_angle_cos": StateVariable("pole_angle_cos", (), "cosine of the pole angle, 1 "
                                        "when upright"),
        "pole_angular_velocity": StateVariable("pole_angular_velocity", (),
                                               "angular velocity of the pole", "rad/s"),
    },
    episode_length=100,
    score_reduction="sum",
    score_range=(0.0, 100.0),
    factory=_no_simulator,
)


def toy_tree() -> SearchTree:
    t = SearchTree("toy-cartpole", capacity=8)
    t.add(Node(1, 0, "init", thought="Reward the pole being upright.", code=fake.GOOD_CODE,
               score=40.0, scaled_score=0.4, seed=11,
               feedback="upright: mean 0.31, max 0.80, min 0.01\ntask score: 40.0"))
    t.add(Node(2, 1, "mutation", thought="Upright times centred, minus effort.",
               code=fake.GOOD_CODE.replace("0.01", "0.02"), score=55.0, scaled_score=0.55,
               seed=12,
               feedback="upright: mean 0.52\neffort: flat at 0.02 (barely moves)\n\n"
                        "Analysis tips:\n'effort' is flat: rescale or drop it.",
               curves={"component/upright": [[1024, 0.31], [2048, 0.52]],
                       "component/effort": [[1024, 0.02], [2048, 0.02]]}))
    t.add(Node(3, 0, "init", thought="Reward cart velocity.", code="def compute_reward(",
               status="failed", error="line 1: def compute_reward(  -> SyntaxError",
               feedback="line 1: def compute_reward(  -> SyntaxError"))
    return t


def request(tree: SearchTree, operator: str = "init", variant: str | None = None,
            seed: int = 7, profile=PROFILES["controlled"]) -> DesignRequest:
    parents = {
        "init": [0],
        "mutation": [2],
        "crossover": [2, 1],
        "path_reasoning": [2, 1, 0],
        "different_thought": [2, 3],
    }[operator]
    return DesignRequest(operator, [tree[i] for i in parents], TASK, seed=seed,
                         variant=variant, node_id=len(tree), profile=profile)
