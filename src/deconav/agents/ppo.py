"""PPO and its variants PPO-S, PPO-SC, PPO-SA and PPO-SCA, in one readable trainer.

Read :func:`train` top to bottom: set up the batched env and the :class:`Learner` (networks,
optimizer, generator), then per iteration (1) :func:`collect_rollout`: ``n_steps`` from every
environment into the preallocated :class:`Rollout`, (2) :func:`compute_advantages` (GAE; with
credit assignment also on the redistributed rewards, mixed by eq. 17), (3)
:meth:`Learner.update`: ``update_epochs`` passes of minibatch updates of the clipped surrogate +
value + entropy (+ the auxiliary NLL of eq. 19), the critic's half of each in a second thread
(``update_threads``), (4) log, evaluate and checkpoint, through the run lifecycle of
:class:`~deconav.agents.run.Run` shared with DDPG and DAgger. The variants are switches in
:class:`~deconav.agents.config.PPOConfig`:

============  ======================  ===================  ====================
variant       reward                  credit_assignment    aux
============  ======================  ===================  ====================
``ppo``       eq. 10 (``base``)       off                  off
``ppo-s``     eq. 14 (shaped)         off                  off
``ppo-sc``    eq. 14                  on                   off
``ppo-sa``    eq. 14                  off                  on
``ppo-sca``   eq. 14                  on                   on
============  ======================  ===================  ====================
"""

from __future__ import annotations

import collections
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from deconav.agents import checkpoint as ckpt
from deconav.agents.advantages import gae, gaussian_nll, mix_advantages, redistribute
from deconav.agents.config import PPOConfig, from_dict
from deconav.agents.networks import ActorCritic
from deconav.agents.policy import evaluate, save_model
from deconav.agents.policy_loss import categorical_clipped_surrogate, clipped_surrogate
from deconav.agents.run import Run, TrainResult, training_seeds
from deconav.agents.run_log import crossed, episode_row, status_text
from deconav.envs.scenario import Scenario
from deconav.envs.vector_env import DecoNavVectorEnv

#: The reward terms of ``info`` averaged per step into each metrics row.
REWARD_TERMS = ("reward_base", "reward_progress", "reward_heading", "reward_clearance")


def train(
    scenario: str | Scenario,
    cfg: PPOConfig | None = None,
    out: str | Path = "runs/ppo",
    resume: bool = False,
    progress: bool = True,
    max_iterations: int | None = None,
    total_steps: int | None = None,
) -> TrainResult:
    """Train a PPO-family agent; everything goes to ``out`` (see the module docstring).

    Args:
        scenario: scenario name or YAML path (or a Scenario).
        cfg: hyperparameters; with ``resume`` the checkpoint's are used and this is ignored.
        out: run directory: ``config.yaml``, ``metrics.csv``, ``tb/``, ``checkpoint.pt``,
            ``model.pt`` (the final policy), ``best.pt`` (the policy of the best evaluation).
        resume: continue the run in ``out`` from its ``checkpoint.pt`` (same RNG streams).
        progress: show a progress bar (or plain lines when not on a terminal).
        max_iterations: stop (with a checkpoint) after this many iterations of this call; for
            tests of resuming.
        total_steps: override ``cfg.total_steps`` (e.g. to extend a resumed run; the learning
            rate schedule then follows the new total; below the run's progress it is refused).
    """
    run = Run(
        scenario, cfg, out, resume=resume, checkpoint_format=ckpt.CHECKPOINT_FORMAT,
        load_config=from_dict, default_config=PPOConfig, total_steps=total_steps,
    )  # fmt: skip
    cfg, final_eval = run.cfg, None
    with run, CriticThread(cfg.update_threads) as critic:
        envs = DecoNavVectorEnv(run.scenario, cfg.num_envs, seed=cfg.seed, **cfg.env.kwargs())
        envs.core.sim.seed(training_seeds(cfg.seed, cfg.num_envs))
        envs.core.seed_layouts(cfg.seed)  # a site scenario: the run's floors
        learner = Learner(envs, cfg)
        buf = Rollout.allocate(cfg.n_steps, cfg.num_envs, learner.obs_dim, learner.discrete)
        recent: collections.deque = collections.deque(maxlen=100)  # (return, outcome)
        if run.state is None:
            if cfg.init_model:
                ckpt.load_weights(learner.agent, cfg.init_model, learner.obs_dim,
                                  learner.num_actions, "init_model")  # fmt: skip
            iteration, global_step, next_obs = 0, 0, torch.from_numpy(envs.reset()[0])
        else:
            iteration, global_step, next_obs = learner.restore(run.state, envs, recent)
        run.begin(
            {"scenario": run.label, **cfg.to_dict()}, iteration=iteration,
            global_step=global_step, title=f"{cfg.algo} {run.label}", progress=progress,
            tensorboard=cfg.tensorboard,
        )  # fmt: skip
        start_step, calls = global_step, 0
        while global_step < cfg.total_steps:
            if run.stopping or (max_iterations is not None and calls >= max_iterations):
                break
            calls, iteration = calls + 1, iteration + 1
            lr = learner.anneal(global_step)
            t_rollout = time.perf_counter()
            next_obs, episodes = collect_rollout(learner, envs, buf, next_obs)
            before, global_step = global_step, global_step + buf.size
            recent.extend(zip(episodes.returns, episodes.outcomes, strict=True))
            t_update = time.perf_counter()
            batch = compute_advantages(learner.agent, buf, next_obs, cfg)
            stats, epochs_done = learner.update(batch, global_step, critic)
            row = {
                "iteration": iteration,
                "global_step": global_step,
                "wall_time": run.wall_time(),
                "steps_per_second": (global_step - start_step) / max(run.elapsed(), 1e-9),
                "lr": lr,
                "rollout_seconds": t_update - t_rollout,
                "update_seconds": time.perf_counter() - t_update,
                "epochs_done": epochs_done,
                "explained_variance": batch.explained_variance(),
                **{k: float(np.mean(v)) for k, v in stats.items()},
                **episode_row(episodes.returns, episodes.lengths, episodes.outcomes),
                **dict(zip(REWARD_TERMS, (buf.terms_sum / buf.size).tolist(), strict=True)),
            }
            finished = global_step >= cfg.total_steps
            if finished or crossed(before, global_step, cfg.eval_every):
                final_eval = evaluate(learner.agent, run.scenario, cfg, run.eval_seeds)
                row.update(run.evaluation_row(final_eval, global_step))
                run.keep_best(final_eval, learner.saver(cfg, run.label), global_step=global_step)
            run.log.write(row)
            run.progress.update(global_step, status_text(row, recent))
            if finished or run.checkpoint_due(before, global_step):
                run.save_checkpoint(learner.checkpoint(envs, iteration, global_step, recent))
        if global_step < cfg.total_steps:  # interrupted or max_iterations reached
            run.save_checkpoint(learner.checkpoint(envs, iteration, global_step, recent))
    learner.saver(cfg, run.label)(run.out / "model.pt", None)
    return TrainResult(run.out, global_step, run.stopping, final_eval, run.wall_time())


# -- the learner: networks, optimizer, generator, and the update ---------------------------------


class Learner:
    """The actor-critic, its Adam optimizer and the generator of its sampling and shuffling."""

    def __init__(self, envs: DecoNavVectorEnv, cfg: PPOConfig):
        self.cfg = cfg
        self.discrete = cfg.env.action_type == "discrete"
        self.obs_dim = int(envs.single_observation_space.shape[0])
        space = envs.single_action_space
        self.num_actions = int(space.n) if self.discrete else int(space.shape[0])
        torch.manual_seed(cfg.seed)
        self.agent = agent = ActorCritic(self.obs_dim, self.num_actions, cfg)
        self.optimizer = torch.optim.Adam(agent.parameters(), lr=cfg.lr, eps=1e-5, fused=True)
        self.actor_params = [*agent.actor_body.parameters(), *agent.action_head.parameters()]
        if not self.discrete:
            self.actor_params.append(agent.log_std)
        self.gen = torch.Generator().manual_seed(cfg.seed)

    def anneal(self, global_step: int) -> float:
        """Set and return the learning rate: linear annealing to 0 at ``total_steps``."""
        cfg = self.cfg
        frac = 1.0 - global_step / cfg.total_steps if cfg.anneal_lr else 1.0
        lr = cfg.lr * frac
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        return lr

    def saver(self, cfg: PPOConfig, label: str):
        """``save(path, extra)`` of the policy in the model format."""
        return lambda path, extra: save_model(
            self.agent, cfg, label, self.obs_dim, self.num_actions, path, extra
        )

    def checkpoint(self, envs, iteration: int, global_step: int, recent) -> dict[str, Any]:
        """The learner's and the environments' part of ``checkpoint.pt``."""
        return {
            "config": self.cfg.to_dict(),
            "iteration": iteration,
            "global_step": global_step,
            "model": self.agent.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.gen.get_state(),
            "env": ckpt.arrays_to_tensors(envs.core.get_state()),
            "recent": [list(x) for x in recent],
        }

    def restore(self, state: dict[str, Any], envs, recent) -> tuple[int, int, torch.Tensor]:
        """Continue from :meth:`checkpoint`: returns the iteration, step and next observation."""
        self.agent.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.gen.set_state(state["generator"])
        envs.reset()  # marks the env started; its state is then overwritten
        envs.core.set_state(ckpt.tensors_to_arrays(state["env"]))
        recent.extend(tuple(x) for x in state["recent"])
        obs = torch.from_numpy(envs.core.obs.copy())
        return int(state["iteration"]), int(state["global_step"]), obs

    def update(self, batch: Batch, global_step: int, critic: CriticThread):
        """``update_epochs`` shuffled passes of minibatch steps (stopped early past
        ``target_kl``). Returns the per-step losses by name and the epochs completed."""
        cfg = self.cfg
        stats: dict[str, list[float]] = collections.defaultdict(list)
        for epoch in range(cfg.update_epochs):
            perm = torch.randperm(batch.size, generator=self.gen)
            for lo in range(0, batch.size, cfg.minibatch_size):
                losses = self.minibatch_step(batch, perm[lo : lo + cfg.minibatch_size],
                                             global_step, critic)  # fmt: skip
                if losses is None:
                    return stats, epoch
                for k, x in losses.items():
                    stats[k].append(float(x.detach()))
        return stats, cfg.update_epochs

    def minibatch_step(self, b: Batch, mb: torch.Tensor, global_step: int, critic: CriticThread):
        """One gradient step on the minibatch ``mb``; None (and no step) past ``target_kl``."""
        cfg, agent = self.cfg, self.agent
        # index_select: 3x faster than b.obs[mb] here, the same copy.
        mb_obs, mb_act, mb_logp, mb_adv, mb_ret, mb_val = (
            x.index_select(0, mb) for x in (b.obs, b.act, b.logp, b.adv, b.ret, b.val)
        )
        mb_ca = (b.ca_ret[mb], b.ca_val[mb]) if b.ca_ret is not None else (None, None)
        self.optimizer.zero_grad(set_to_none=True)
        # The critic's half runs beside the actor's (update_threads = 2): the two networks share
        # no parameters, so every gradient is bitwise the one of a single thread; only the
        # clipping and Adam below need both.
        critic_args = (agent, mb_obs, mb_ret, mb_val, *mb_ca, cfg)
        pending = critic.submit(critic_args)
        head, h, aux = agent.policy(mb_obs)
        if cfg.norm_adv:
            mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
        # The clipped surrogate, the mean entropy, and two statistics: the k3 estimate of
        # KL(old || new) and the fraction of ratios clipped.
        if agent.discrete:  # one compiled pass, forward and backward
            pg_loss, ent, approx_kl, clip_frac = categorical_clipped_surrogate(
                head, mb_act, mb_logp, mb_adv, cfg.clip_coef
            )
        else:
            logp, entropy = agent.log_prob_entropy(head, mb_act)
            pg_loss, ent, approx_kl, clip_frac = clipped_surrogate(
                logp, entropy, mb_logp, mb_adv, cfg.clip_coef
            )
        if cfg.target_kl is not None and approx_kl > 1.5 * cfg.target_kl:
            if pending is not None:
                pending.result()  # its gradients are discarded with this step
            return None
        aux_loss = torch.zeros(())
        if cfg.aux:
            mean, logvar = agent.aux_for_actions(h, aux, mb_act)
            aux_loss = gaussian_nll(mean, logvar, b.rew[mb], cfg.aux_beta)
        (pg_loss - cfg.ent_coef * ent + cfg.aux_coef * aux_loss).backward()
        v_loss, ca_loss = pending.result() if pending else _critic_backward(*critic_args)
        loss = (
            pg_loss.detach()
            - cfg.ent_coef * ent.detach()
            + cfg.vf_coef * (v_loss + ca_loss)
            + cfg.aux_coef * aux_loss.detach()
        )
        if global_step <= cfg.actor_frozen_steps:
            for p in self.actor_params:
                p.grad = None
        torch.nn.utils.clip_grad_norm_(agent.parameters(), cfg.max_grad_norm)
        self.optimizer.step()
        return {
            "loss": loss, "policy_loss": pg_loss, "value_loss": v_loss, "ca_value_loss": ca_loss,
            "aux_loss": aux_loss, "entropy": ent, "approx_kl": approx_kl, "clip_fraction": clip_frac,
        }  # fmt: skip


class CriticThread:
    """With ``update_threads = 2``, one worker thread for the critic's half of each minibatch
    step (with 1, :meth:`submit` returns None and the step runs it inline)."""

    def __init__(self, update_threads: int):
        self._pool = (
            ThreadPoolExecutor(
                1, "deconav-critic", initializer=torch.set_flush_denormal, initargs=(True,)
            )
            if update_threads == 2
            else None
        )

    def submit(self, args: tuple) -> Future | None:
        return self._pool.submit(_critic_backward, *args) if self._pool is not None else None

    def __enter__(self) -> CriticThread:
        return self

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool.shutdown()


def _critic_backward(
    agent: ActorCritic,
    obs: torch.Tensor,
    ret: torch.Tensor,
    old_v: torch.Tensor,
    ca_ret: torch.Tensor | None,
    old_ca_v: torch.Tensor | None,
    cfg: PPOConfig,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The critic's half of a minibatch step: the value loss (and CACritic's, with credit
    assignment), times ``vf_coef``, backpropagated into the critic. Returns both losses."""
    v, v_ca = agent.values(obs)
    v_loss = _value_loss(v, ret, old_v, cfg)
    ca_loss = _value_loss(v_ca, ca_ret, old_ca_v, cfg) if ca_ret is not None else torch.zeros(())
    (cfg.vf_coef * (v_loss + ca_loss)).backward()
    return v_loss.detach(), ca_loss.detach()


def _value_loss(v: torch.Tensor, ret: torch.Tensor, old: torch.Tensor, cfg: PPOConfig):
    if not cfg.clip_vloss:
        return 0.5 * (v - ret).pow(2).mean()
    clipped = old + (v - old).clamp(-cfg.clip_coef, cfg.clip_coef)
    return 0.5 * torch.max((v - ret).pow(2), (clipped - ret).pow(2)).mean()


# -- 1. the rollout ------------------------------------------------------------------------------


@dataclass
class Rollout:
    """Preallocated storage of one rollout, ``(T, N)`` per field (T steps of N environments)."""

    obs: torch.Tensor
    act: torch.Tensor
    logp: torch.Tensor
    rew: torch.Tensor
    outcome: torch.Tensor  # the goal / collision part of the reward, at terminals
    term: torch.Tensor
    done: torch.Tensor
    val: torch.Tensor
    ca_val: torch.Tensor
    trunc_val: torch.Tensor  # V(final obs) where truncated
    trunc_ca_val: torch.Tensor
    terms_sum: np.ndarray  # reward_base, progress, heading, clearance summed over the rollout

    @classmethod
    def allocate(cls, T: int, N: int, obs_dim: int, discrete: bool) -> Rollout:
        zeros = lambda: torch.zeros((T, N))  # noqa: E731
        flags = lambda: torch.zeros((T, N), dtype=torch.bool)  # noqa: E731
        act = torch.zeros((T, N), dtype=torch.long) if discrete else torch.zeros((T, N, 2))
        return cls(
            obs=torch.zeros((T, N, obs_dim)), act=act, logp=zeros(), rew=zeros(),
            outcome=zeros(), term=flags(), done=flags(), val=zeros(), ca_val=zeros(),
            trunc_val=zeros(), trunc_ca_val=zeros(), terms_sum=np.zeros(len(REWARD_TERMS)),
        )  # fmt: skip

    @property
    def steps(self) -> int:
        return self.obs.shape[0]

    @property
    def size(self) -> int:
        """Transitions in the rollout, ``T * N``."""
        return self.obs.shape[0] * self.obs.shape[1]


@dataclass
class Episodes:
    """Returns, lengths and outcomes of the episodes that ended during a rollout."""

    returns: list = field(default_factory=list)
    lengths: list = field(default_factory=list)
    outcomes: list = field(default_factory=list)


def collect_rollout(
    learner: Learner, envs: DecoNavVectorEnv, buf: Rollout, next_obs: torch.Tensor
) -> tuple[torch.Tensor, Episodes]:
    """Fill ``buf`` with ``T`` steps of every environment, sampling from the policy; returns
    the observation after the last step and the episodes that ended."""
    agent, gen, scale = learner.agent, learner.gen, learner.cfg.reward_scale
    episodes = Episodes()
    buf.terms_sum[:] = 0.0
    for t in range(buf.steps):
        buf.obs[t] = next_obs
        with torch.inference_mode():
            head, _, _ = agent.policy(next_obs)
            action, logp = agent.sample(head, gen)
            v, v_ca = agent.values(next_obs)
        buf.act[t] = action
        buf.logp[t] = logp
        buf.val[t] = v
        if v_ca is not None:
            buf.ca_val[t] = v_ca
        obs_np, reward, term, trunc, info = envs.step(action.numpy())
        next_obs = torch.from_numpy(obs_np)
        buf.rew[t] = torch.from_numpy(reward * scale)
        buf.term[t] = torch.from_numpy(term)
        buf.done[t] = torch.from_numpy(term | trunc)
        buf.outcome[t] = torch.from_numpy(np.where(term, info["reward_base"], 0.0) * scale)
        buf.terms_sum += [info[k].sum() for k in REWARD_TERMS]
        if trunc.any():
            rows = np.flatnonzero(trunc)
            with torch.no_grad():
                fv, fv_ca = agent.values(torch.from_numpy(info["final_obs"][rows]))
            buf.trunc_val[t, rows] = fv
            if fv_ca is not None:
                buf.trunc_ca_val[t, rows] = fv_ca
        if "episode" in info:
            rows = np.flatnonzero(info["_episode"])
            ep = info["episode"]
            episodes.returns += ep["r"][rows].tolist()
            episodes.lengths += ep["l"][rows].tolist()
            episodes.outcomes += ep["outcome"][rows].tolist()
    return next_obs, episodes


# -- 2. advantages -------------------------------------------------------------------------------


@dataclass
class Batch:
    """A rollout flattened to ``T * N`` samples, with its advantages and value targets."""

    obs: torch.Tensor
    act: torch.Tensor
    logp: torch.Tensor
    adv: torch.Tensor
    ret: torch.Tensor
    val: torch.Tensor
    rew: torch.Tensor
    ca_ret: torch.Tensor | None  # CACritic's targets, with credit assignment
    ca_val: torch.Tensor

    @property
    def size(self) -> int:
        return self.obs.shape[0]

    def explained_variance(self) -> float:
        """1 - Var(returns - values) / Var(returns): how much of the targets V predicted."""
        var_ret = float(self.ret.var())
        return 1.0 - float((self.ret - self.val).var()) / var_ret if var_ret > 0 else float("nan")


def compute_advantages(
    agent: ActorCritic, buf: Rollout, next_obs: torch.Tensor, cfg: PPOConfig
) -> Batch:
    """GAE on the rewards (bootstrapping from V of the final observation where an episode was
    truncated); with credit assignment also on the redistributed rewards, mixed by eq. 17."""
    with torch.no_grad():
        last_v, last_v_ca = agent.values(next_obs)
    trunc_mask = buf.done & ~buf.term
    next_val = torch.cat([buf.val[1:], last_v[None]])
    next_val = torch.where(trunc_mask, buf.trunc_val, next_val)
    adv, ret = gae(buf.rew, buf.val, next_val, buf.term, buf.done, cfg.gamma, cfg.gae_lambda)
    ca_ret = None
    if cfg.credit_assignment:
        ca_rew = redistribute(buf.rew, buf.outcome, buf.term, buf.done, cfg.ca_segments, cfg.gamma)
        next_ca = torch.cat([buf.ca_val[1:], last_v_ca[None]])
        next_ca = torch.where(trunc_mask, buf.trunc_ca_val, next_ca)
        adv_ca, ca_ret = gae(
            ca_rew, buf.ca_val, next_ca, buf.term, buf.done, cfg.gamma, cfg.gae_lambda
        )
        adv = mix_advantages(adv, adv_ca, cfg.ca_kappa, cfg.ca_lambda)
    n = buf.size
    return Batch(
        obs=buf.obs.reshape(n, buf.obs.shape[2]),
        act=buf.act.reshape(n, *buf.act.shape[2:]),
        logp=buf.logp.reshape(-1),
        adv=adv.reshape(-1),
        ret=ret.reshape(-1),
        val=buf.val.reshape(-1),
        rew=buf.rew.reshape(-1),
        ca_ret=ca_ret.reshape(-1) if ca_ret is not None else None,
        ca_val=buf.ca_val.reshape(-1),
    )
