"""The experiments of ``deconav reproduce``, as data: what is trained and evaluated on which
scenario, the budgets of each profile, the paper's reference numbers, the method labels and where
the files go. The job list (:mod:`deconav.evaluation.reproduce`) and the report
(:mod:`deconav.evaluation.paper_report`, :mod:`deconav.evaluation.paper_results`) both read this
module; it imports neither.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from deconav.envs.sites import HELD_OUT_SEED

PAPER_TABLE_I = {"PPO-S": 94.0, "DDPG": 80.0, "A*": 66.0, "RRT": 42.0}
"""The paper's Table I: success (%) over 50 trials on static environment 2."""

TRAINING = {
    "env1-static": ("ppo", "ppo-s", "ppo-sc", "ppo-sa", "ddpg"),
    "env1-dynamic": ("ppo", "ppo-s", "ppo-sc", "ppo-sa"),
    "env2-static": ("ppo-s", "ppo-sca", "ddpg"),
    "env2-dynamic": ("ppo-sa",),
}
PLANNERS = {
    "env1-static": ("astar", "rrt-connect", "rrt-star", "rrt"),
    "env2-static": ("astar", "rrt-connect", "rrt-star", "rrt"),
    "env1-dynamic": ("astar", "astar-replan"),
    "env2-dynamic": ("astar", "astar-replan"),
}
SHIPPED = {
    "env1-dynamic": ("ppo-sca-lookahead",),
    "env2-dynamic": ("ppo-sca-lookahead",),
}
"""Beyond the paper: shipped models of the dynamic scenes whose observation adds obstacle tracks
and the action lookahead (docs/benchmarks-archive.md). They are evaluated beside the paper's methods,
not retrained (20-75 min per seed); their ``info.json`` holds the commands that made them."""


def shipped_models(scenario: str):
    """``(name, method, path)`` of each ``SHIPPED`` model of ``scenario`` that this checkout has
    (``models/SCENARIO/NAME``; an installed package has none); ``method`` names its evaluation."""
    for name in SHIPPED.get(scenario, ()):
        path = Path(__file__).resolve().parents[3] / "models" / scenario / name
        if (path / "model.pt").is_file():
            yield name, f"shipped-{name}", path


@dataclass(frozen=True)
class HeldOut:
    """One scenario of the generalisation suite (issue 23's bars).

    Args:
        scenario: built-in scenario name.
        bar: the success rate the generalist must reach there.
        what: what the scenario asks of a policy trained on generated floors only.
    """

    scenario: str
    bar: float
    what: str


GENERALISATION_SUITE = (
    HeldOut("site-static", 0.95, "unseen generated floors"),
    HeldOut("site-dynamic", 0.85, "unseen floors with workers, carts, dropped material"),
    HeldOut("env1-static", 0.95, "the paper's room 1, zero-shot"),
    HeldOut("env2-static", 0.95, "the paper's room 2, zero-shot"),
    HeldOut("env1-dynamic", 0.85, "room 1 with moving obstacles, zero-shot"),
    HeldOut("env2-dynamic", 0.80, "room 2 with moving obstacles, zero-shot"),
    HeldOut("floor20-far", 0.90, "the 20 m floor plan, start and goal >= 10 m apart"),
)
"""The held-out suite of the generalisation bars: every method runs the same episodes of each
scenario, seeds ``GENERALISATION_SEED .. + episodes - 1`` (held-out layouts on the sites; the
generalist never trained on the others at all)."""

GENERALISATION_SEED = HELD_OUT_SEED
"""The suite's first episode seed, on every scenario of it."""

GENERALISATION_METHODS = (
    "generalist", "astar-known-plan", "astar", "astar-replan-known-plan", "astar-replan",
)  # fmt: skip
"""The rows: the generalist model, then A* with the tracker and replanning A*, each planning on
the known plan (the honest baselines) and on the true map (an oracle of the clutter)."""

GENERALISATION_LABEL = {
    "generalist": "generalist policy",
    "astar-known-plan": "A* + tracker, known plan",
    "astar": "A* + tracker, true map",
    "astar-replan-known-plan": "replanning A*, known plan",
    "astar-replan": "replanning A*, true map",
}
"""How the generalisation section names its rows."""

BASELINE = "astar-replan-known-plan"
"""The method the generalist is held against: what a robot with the plan and a lidar runs."""

GENERALIST_MODEL = Path(__file__).resolve().parents[3] / "models" / "sites" / "generalist"
"""Where the checkout ships the generalist (``--generalist DIR`` evaluates another model)."""


PICTURES = {
    "env2-static": ("ppo-s", "ppo-sca", "ddpg", "astar", "rrt-connect", "rrt-star", "rrt"),
    "env1-dynamic": ("ppo-sa", "astar-replan"),
}


@dataclass(frozen=True)
class Profile:
    """Budgets of one reproduction.

    Args:
        name: ``full``, ``quick`` or ``smoke``.
        seeds: training seeds of every (variant, scenario).
        steps: PPO environment steps per scenario.
        ddpg_steps: DDPG environment steps per scenario.
        episodes: held-out evaluation episodes per method and scenario (Wilson intervals).
        table_episodes: episodes of the Table I suite (the paper's 50).
        eval_every: steps between the periodic evaluations that make the curves.
        eval_episodes: episodes of each periodic evaluation.
        overrides: extra ``--set`` fields per (scenario, algo) pattern (``fnmatch``: ``ppo*``).
        held_out_episodes: episodes per method and scenario of the generalisation suite.
    """

    name: str
    seeds: tuple[int, ...]
    steps: dict[str, int]
    ddpg_steps: dict[str, int]
    episodes: int
    table_episodes: int
    eval_every: int
    eval_episodes: int
    overrides: dict[tuple[str, str], tuple[str, ...]] = field(default_factory=dict)
    held_out_episodes: int = 1000


# On env2, every PPO variant gets the geodesic path hint, a constant learning rate and a smaller
# entropy bonus: what took PPO-SCA to 99.5 % on env2-static (docs/benchmarks-archive.md), and what the
# pretrained models use.
_ENV2_BEST = ("path_hint=true", "anneal_lr=false", "ent_coef=0.003")

PROFILES = {
    "full": Profile(
        "full", (0, 1, 2),
        {"env1-static": 600_000, "env1-dynamic": 1_500_000, "env2-static": 3_000_000,
         "env2-dynamic": 3_000_000},
        {"env1-static": 300_000, "env2-static": 300_000},
        episodes=1000, table_episodes=50, eval_every=100_000, eval_episodes=100,
        overrides={("env2-*", "ppo*"): _ENV2_BEST}, held_out_episodes=1000,
    ),
    "quick": Profile(
        "quick", (0, 1, 2),
        {"env1-static": 150_000, "env1-dynamic": 150_000, "env2-static": 300_000,
         "env2-dynamic": 150_000},
        {"env1-static": 20_000, "env2-static": 20_000},
        episodes=200, table_episodes=50, eval_every=25_000, eval_episodes=50,
        overrides={("env2-*", "ppo*"): _ENV2_BEST}, held_out_episodes=10,
    ),
    "smoke": Profile(
        "smoke", (0,),
        dict.fromkeys(TRAINING, 4096),
        {"env1-static": 600, "env2-static": 600},
        episodes=4, table_episodes=3, eval_every=2048, eval_episodes=3,
        overrides={("*", "ppo*"): ("num_envs=8", "n_steps=64"),
                   ("*", "ddpg"): ("learning_starts=256", "num_envs=2", "log_every=200")},
        held_out_episodes=2,
    ),
}  # fmt: skip


@dataclass
class Layout:
    """Where a reproduction keeps its files, under ``root``."""

    root: Path

    def run(self, scenario: str, algo: str, seed: int) -> Path:
        return self.root / "runs" / scenario / f"{algo}-s{seed}"

    def eval_json(self, scenario: str, method: str, episodes: int) -> Path:
        return self.root / "evals" / scenario / f"{method}-{episodes}.json"

    def held_out_json(self, scenario: str, method: str, episodes: int) -> Path:
        """A method's evaluation on the generalisation suite (its own seeds, its own folder)."""
        return self.root / "generalisation" / scenario / f"{method}-{episodes}.json"

    def picture(self, scenario: str, method: str) -> Path:
        return self.root / "pictures" / f"{scenario}-{method}.png"


LABEL = {
    "ppo": "PPO",
    "ppo-s": "PPO-S",
    "ppo-sc": "PPO-SC",
    "ppo-sa": "PPO-SA",
    "ppo-sca": "PPO-SCA",
    "ddpg": "DDPG",
    "astar": "A*",
    "astar-replan": "A* (replanning)",
    "rrt": "RRT",
    "rrt-connect": "RRT-Connect",
    "rrt-star": "RRT*",
    "ppo-sca-lookahead": "PPO-SCA with tracks and lookahead",
}
"""How the report names each method."""
