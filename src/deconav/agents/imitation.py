"""DAgger (Ross, Gordon and Bagnell, 2011): a policy learns to act as a teacher controller does,
in the states the policy itself reaches.

    round 0   the teacher drives; every state is labelled by the teacher
    round r   the student drives (the teacher's action is taken instead with probability
              beta ** r); the teacher labels every state the student reaches
    after each round the student is fitted on everything collected so far:
              cross-entropy to the teacher's target distribution plus the expected regret of
              the student's choice, the critic to the discounted returns seen, the auxiliary
              heads (PPO-SA) to the rewards of the actions taken

A label is a cost per action. A teacher with ``action_costs(obs, info)`` (the predictive
controller: how near the goal the best sequence starting with each action gets) ranks all of
them, and the target is ``softmax(-(cost - min cost) / temperature)``: among the near-ties that
a search produces, its single choice would be a noisy label. Any other controller names one
action (cost 0, the others 1 m: a one-hot target).

The student is a PPO-family :class:`~deconav.agents.networks.ActorCritic` saved in the PPO model
format, so it evaluates and renders like any trained policy and can start a PPO run
(``init_model``). The teacher is any :class:`~deconav.planners.base.Controller` made from the
env's core, e.g. the map-based predictive controller: the student sees only its observation.

Run directory: ``config.yaml``, ``metrics.csv`` (one row per round), ``checkpoint.pt`` (data,
networks, optimizer; ``resume=True`` continues after the last finished round), ``model.pt`` (the
latest student) and ``best.pt`` (the student of the best evaluation).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from deconav.agents import checkpoint as ckpt
from deconav.agents.advantages import gaussian_nll
from deconav.agents.config import PPOConfig, from_dict
from deconav.agents.cpu import configure_small_networks
from deconav.agents.networks import ActorCritic, log_softmax
from deconav.agents.policy import evaluate, save_model
from deconav.agents.run import Run
from deconav.envs.core import COLLISION, SUCCESS, TIMEOUT
from deconav.envs.nav_env import DecoNavEnv
from deconav.workers import process_pool

CHECKPOINT_FORMAT = "deconav-imitation-checkpoint/1"

TeacherFactory = Callable[[Any], Any]
"""``factory(core) -> Controller`` for a single-env :class:`~deconav.envs.core.NavCore`."""


@dataclass
class ImitationConfig:
    """How DAgger collects and fits. The student's networks and env come from a PPOConfig."""

    rounds: int = 6
    """Collection rounds (round 0 is the teacher's own driving)."""
    episodes_per_round: int = 100
    """Episodes collected per round."""
    beta: float = 0.5
    """In round r the teacher's action is taken with probability beta ** r (DAgger's mixing)."""
    epochs: int = 8
    """Passes over the aggregated data after each round."""
    minibatch_size: int = 256
    """Samples per gradient step."""
    lr: float = 1e-3
    """Adam step size of the fit."""
    regret_coef: float = 10.0
    """Weight of the expected regret ``sum_a pi(a) min(cost_a - min cost, regret_clip)``: where an
    action is fatal the cross-entropy alone weighs that state no more than any other."""
    regret_clip: float = 1.0
    """Metres at which an action's regret is capped (a fatal action costs 100 m)."""
    temperature: float = 0.005
    """Metres of cost per unit of logit in the target distribution: a half-speed step (0.022 m
    behind) gets about 1 % of the weight of the best, turning choices within millimetres share."""
    seed: int = 0
    """Seeds the networks, the mixing and the episodes (disjoint from held-out suites)."""
    workers: int = 1
    """Processes that drive episodes in parallel (the teacher is the slow part)."""
    eval_episodes: int = 200
    """Greedy evaluation of the student after each round, on the PPO config's eval seeds."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def episode_seeds(cfg: ImitationConfig, round_: int) -> list[int]:
    """Episode seeds of one round: 2e6 and up, clear of held-out suites (0 up) and of the
    training-time evaluation set (1e6 up)."""
    lo = 2_000_000 + 100_000 * cfg.seed + cfg.episodes_per_round * round_
    return list(range(lo, lo + cfg.episodes_per_round))


# -- collection (runs in worker processes) -------------------------------------------------------


def collect(
    scenario: str,
    ppo_cfg: dict[str, Any],
    teacher: TeacherFactory,
    student: dict[str, Any] | None,
    seeds: list[int],
    beta: float,
    rng_seed: int,
) -> dict[str, np.ndarray]:
    """Drive one episode per seed and label every state with the teacher's action costs.

    Args:
        scenario: scenario name or path.
        ppo_cfg: the student's PPOConfig as a dict (env options, gamma, reward scale).
        teacher: builds the labelling controller from the env's core.
        student: ``{"model", "obs_dim", "num_actions"}`` of the student, or None (teacher drives).
        seeds: one episode each.
        beta: probability that the teacher's action is the one taken at a step.
        rng_seed: seeds the mixing draws.

    Returns arrays ``obs``, ``cost`` (the teacher's, per action), ``taken``, ``reward`` (scaled as in PPO),
    ``ret`` (discounted return from each step to the episode's end) and per episode ``outcome``.
    """
    configure_small_networks()
    cfg = from_dict(ppo_cfg, "imitation config")
    env = DecoNavEnv(scenario, **cfg.env.kwargs())
    ctrl = teacher(env.core)
    agent = None
    if student is not None:
        agent = ActorCritic(student["obs_dim"], student["num_actions"], cfg)
        agent.load_state_dict(student["model"])
        agent.eval()
    rng = np.random.default_rng(rng_seed)
    ranks = hasattr(ctrl, "action_costs")
    n_act = int(env.action_space.n)
    obs_l, cost_l, taken_l, rew_l, ret_l, outcomes = [], [], [], [], [], []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        ctrl.reset(info)
        rewards = []
        while True:
            if ranks:  # the teacher ranks every action
                cost = np.asarray(ctrl.action_costs(obs, info), dtype=np.float64)
            else:  # it names one: cost 0 for it, 1 m for the others
                cost = np.ones(n_act)
                cost[int(ctrl.act(obs, info))] = 0.0
            action = int(np.argmin(cost))
            if agent is not None and rng.random() >= beta:
                with torch.no_grad():
                    head, _, _ = agent.policy(torch.as_tensor(obs, dtype=torch.float32)[None])
                action = int(agent.greedy(head)[0])
            obs_l.append(obs)
            cost_l.append(cost)
            taken_l.append(action)
            obs, reward, terminated, truncated, info = env.step(action)
            rewards.append(reward * cfg.reward_scale)
            if terminated or truncated:
                break
        ret, g = np.empty(len(rewards)), 0.0
        for t in range(len(rewards) - 1, -1, -1):  # truncation (rare) is treated as an end
            g = rewards[t] + cfg.gamma * g
            ret[t] = g
        rew_l += rewards
        ret_l.append(ret)
        outcomes.append(info["outcome"])
    return {
        "obs": np.asarray(obs_l, dtype=np.float32),
        "cost": np.asarray(cost_l, dtype=np.float32),
        "taken": np.asarray(taken_l, dtype=np.int64),
        "reward": np.asarray(rew_l, dtype=np.float32),
        "ret": np.concatenate(ret_l).astype(np.float32),
        "outcome": np.asarray(outcomes, dtype=np.int64),
    }


def _concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


# -- fitting -------------------------------------------------------------------------------------


def fit(
    agent: ActorCritic,
    optimizer: torch.optim.Optimizer,
    data: dict[str, torch.Tensor],
    cfg: PPOConfig,
    icfg: ImitationConfig,
    gen: torch.Generator,
) -> dict[str, float]:
    """``icfg.epochs`` passes of minibatch steps on the imitation, critic and auxiliary losses."""
    n = len(data["taken"])
    gap = data["cost"] - data["cost"].min(-1, keepdim=True).values
    target = torch.softmax(-gap / icfg.temperature, dim=-1)
    regret = gap.clamp(max=icfg.regret_clip)
    sums = {"imitation_loss": 0.0, "value_loss": 0.0, "aux_loss": 0.0}
    steps = 0
    for _ in range(icfg.epochs):
        perm = torch.randperm(n, generator=gen)
        for lo in range(0, n, icfg.minibatch_size):
            mb = perm[lo : lo + icfg.minibatch_size]
            obs = data["obs"][mb]
            head, h, aux = agent.policy(obs)
            logp = log_softmax(head)
            imitation = -(target[mb] * logp).sum(-1).mean()
            imitation = imitation + icfg.regret_coef * (logp.exp() * regret[mb]).sum(-1).mean()
            v, v_ca = agent.values(obs)
            value = (v - data["ret"][mb]).pow(2).mean()
            if v_ca is not None:  # no redistribution here: the CACritic starts from V's target
                value = value + (v_ca - data["ret"][mb]).pow(2).mean()
            aux_loss = torch.zeros(())
            if cfg.aux:
                mean, logvar = agent.aux_for_actions(h, aux, data["taken"][mb])
                aux_loss = gaussian_nll(mean, logvar, data["reward"][mb], cfg.aux_beta)
            loss = imitation + cfg.vf_coef * value + cfg.aux_coef * aux_loss
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(agent.parameters(), cfg.max_grad_norm)
            optimizer.step()
            for k, x in (
                ("imitation_loss", imitation),
                ("value_loss", value),
                ("aux_loss", aux_loss),
            ):
                sums[k] += float(x.detach())
            steps += 1
    return {k: s / max(steps, 1) for k, s in sums.items()}


def near_best(agent: ActorCritic, data: dict[str, np.ndarray], temperature: float) -> float:
    """Share of states where the student's greedy action costs at most ``temperature`` more than
    the teacher's best (for a one-hot teacher: the student picks the teacher's action)."""
    with torch.no_grad():
        head, _, _ = agent.policy(torch.from_numpy(data["obs"]))
        choice = agent.greedy(head).numpy()
    cost = data["cost"]
    regret = cost[np.arange(len(choice)), choice] - cost.min(-1)
    return float((regret <= temperature).mean())


# -- the loop ------------------------------------------------------------------------------------

#: Columns of a DAgger run's ``metrics.csv``, one row per round.
IMITATION_COLUMNS = (
    "round", "beta", "episodes", "samples", "driven_success", "near_best_before_fit",
    "imitation_loss", "value_loss", "aux_loss", "eval_success", "eval_collision", "eval_timeout",
    "collect_seconds", "fit_seconds", "wall_time",
)  # fmt: skip


@dataclass
class ImitationResult:
    out: Path
    rounds_done: int
    samples: int
    best_eval: float
    wall_time: float


def imitate(
    scenario: str,
    teacher: TeacherFactory,
    cfg: PPOConfig | None,
    icfg: ImitationConfig | None,
    out: str | Path,
    teacher_name: str = "teacher",
    resume: bool = False,
    log: Callable[[str], None] = print,
) -> ImitationResult:
    """Run DAgger with ``teacher`` and save the student as a PPO model (see the module docstring).

    The run lifecycle is :class:`~deconav.agents.run.Run`'s: a checkpoint after every round,
    and Ctrl-C / SIGTERM stop after the round in progress (a second one at once).

    Args:
        scenario: scenario name or YAML path.
        teacher: ``factory(core) -> Controller``; must be picklable when ``icfg.workers > 1``.
        cfg: the student's networks, observation (beams, tracks, frames) and reward scale.
        icfg: rounds, episodes, mixing and fit.
        out: run directory.
        teacher_name: recorded in ``config.yaml``.
        resume: continue after the last round saved in ``out/checkpoint.pt`` (its configs win).
        log: where one line per round goes.
    """
    run = Run(
        scenario, cfg, out, resume=resume, checkpoint_format=CHECKPOINT_FORMAT,
        load_config=from_dict, default_config=PPOConfig, sim_threads=False,
    )  # fmt: skip
    cfg, state = run.cfg, run.state
    icfg = ImitationConfig(**state["imitation"]) if state is not None else icfg or ImitationConfig()
    run.eval_seeds = range(cfg.eval_seed, cfg.eval_seed + icfg.eval_episodes)
    probe = DecoNavEnv(run.scenario, **cfg.env.kwargs())
    obs_dim = int(probe.observation_space.shape[0])
    num_actions = int(probe.action_space.n)
    torch.manual_seed(icfg.seed)
    agent = ActorCritic(obs_dim, num_actions, cfg)
    optimizer = torch.optim.Adam(agent.parameters(), lr=icfg.lr)
    gen = torch.Generator().manual_seed(icfg.seed)
    data: dict[str, np.ndarray] | None = None
    last_round = -1
    if state is not None:
        agent.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        gen.set_state(state["generator"])
        data, last_round = ckpt.tensors_to_arrays(state["data"]), int(state["round"])

    def save(path: Path, extra: dict | None) -> None:
        save_model(agent, cfg, run.label, obs_dim, num_actions, path, extra)

    record = {"scenario": run.label, "teacher": teacher_name, "imitation": icfg.to_dict(),
              **cfg.to_dict()}  # fmt: skip
    with run, _workers(icfg.workers) as pool:
        run.begin(
            record, iteration=last_round, global_step=0, columns=IMITATION_COLUMNS,
            iteration_column="round", flush_denormal=False,
        )  # fmt: skip
        for r in range(last_round + 1, icfg.rounds):
            if run.stopping:
                break
            student = None
            if r > 0:
                student = {"model": agent.state_dict(), "obs_dim": obs_dim,
                           "num_actions": num_actions}  # fmt: skip
            t0 = time.perf_counter()
            new_data = collect_round(str(scenario), cfg, icfg, teacher, student, r, pool)
            collect_s = time.perf_counter() - t0
            agreement = near_best(agent, new_data, icfg.temperature)  # before this round's fit
            data = new_data if data is None else _concat([data, new_data])
            tensors = {k: torch.from_numpy(v) for k, v in data.items() if k != "outcome"}
            t1 = time.perf_counter()
            losses = fit(agent, optimizer, tensors, cfg, icfg, gen)
            fit_s = time.perf_counter() - t1
            ev = evaluate(agent, run.scenario, cfg, run.eval_seeds)
            run.keep_best(ev, save, imitation_round=r, teacher=teacher_name)
            save(run.out / "model.pt", {"imitation_round": r, "teacher": teacher_name})
            row = {
                "round": r, "beta": icfg.beta**r, "episodes": icfg.episodes_per_round,
                "samples": len(data["taken"]),
                "driven_success": float((new_data["outcome"] == SUCCESS).mean()),
                "near_best_before_fit": agreement, **losses,
                "eval_success": ev.rate(SUCCESS), "eval_collision": ev.rate(COLLISION),
                "eval_timeout": ev.rate(TIMEOUT), "collect_seconds": collect_s,
                "fit_seconds": fit_s, "wall_time": run.wall_time(),
            }  # fmt: skip
            run.log.write(row)
            run.save_checkpoint(
                {"config": cfg.to_dict(), "imitation": icfg.to_dict(), "round": r,
                 "model": agent.state_dict(), "optimizer": optimizer.state_dict(),
                 "generator": gen.get_state(), "data": ckpt.arrays_to_tensors(data)}
            )  # fmt: skip
            last_round = r
            log(
                f"round {r}: {len(data['taken']):,} samples, driven success "
                f"{row['driven_success']:.0%}, near the teacher's best {agreement:.0%}, eval success "
                f"{row['eval_success']:.0%} collision {row['eval_collision']:.0%} "
                f"({collect_s:.0f} s collect, {fit_s:.0f} s fit)"
            )
    n = len(data["taken"]) if data is not None else 0
    return ImitationResult(run.out, last_round + 1, n, run.best_eval, run.wall_time())


def collect_round(
    scenario: str,
    cfg: PPOConfig,
    icfg: ImitationConfig,
    teacher: TeacherFactory,
    student: dict[str, Any] | None,
    round_: int,
    pool,
) -> dict[str, np.ndarray]:
    """The episodes of one round, in chunks over the worker processes (``pool`` None: here)."""
    seeds = episode_seeds(icfg, round_)
    chunks = [c.tolist() for c in np.array_split(seeds, max(1, icfg.workers * 4)) if len(c)]
    beta = icfg.beta**round_
    args = [
        (scenario, cfg.to_dict(), teacher, student, c, beta, icfg.seed * 1000 + round_ * 100 + i)
        for i, c in enumerate(chunks)
    ]
    if pool is None:
        return _concat([collect(*a) for a in args])
    return _concat(list(pool.map(collect, *zip(*args, strict=True))))


@contextlib.contextmanager
def _workers(n: int):
    """A process pool of ``n`` workers (None for one: collection runs in this process)."""
    pool = process_pool(n) if n > 1 else None
    try:
        yield pool
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
