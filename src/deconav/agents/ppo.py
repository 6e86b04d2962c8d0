"""PPO and its variants PPO-S, PPO-SC, PPO-SA and PPO-SCA, in one readable trainer.

Read :func:`train` top to bottom: set up the batched env and the networks, then per iteration
(1) collect ``n_steps`` from every environment into preallocated tensors, (2) compute advantages
(GAE; with credit assignment also on the redistributed rewards, mixed by eq. 17), (3) run
``update_epochs`` passes of minibatch updates of the clipped surrogate + value + entropy (+ the
auxiliary NLL of eq. 19), the critic's half of each in a second thread (``update_threads``),
(4) log, evaluate and checkpoint. The variants are switches in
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
import dataclasses
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from deconav.agents import checkpoint as ckpt
from deconav.agents.advantages import gae, gaussian_nll, mix_advantages, redistribute
from deconav.agents.config import PPOConfig, from_dict
from deconav.agents.cpu import configure_small_networks
from deconav.agents.networks import ActorCritic
from deconav.agents.policy_loss import categorical_clipped_surrogate, clipped_surrogate
from deconav.agents.run_log import (
    Progress,
    RunLog,
    StopSignal,
    crossed,
    episode_row,
    eval_row,
    status_text,
)
from deconav.envs.core import COLLISION, SUCCESS, TIMEOUT
from deconav.envs.episodes import EpisodeBatch, optimal_lengths, run_seeded_episodes
from deconav.envs.scenario import Scenario, load_scenario
from deconav.envs.vector_env import DecoNavVectorEnv
from deconav.sim import set_sim_threads


def env_options(cfg: PPOConfig) -> dict[str, Any]:
    """Keyword arguments of the env that the config decides (the same for training and eval)."""
    reward = {"preset": cfg.reward, **cfg.reward_options}
    opts: dict[str, Any] = {
        "reward": reward,
        "action_type": cfg.action_type,
        "frame_stack": cfg.frame_stack,
        "lidar_scale": cfg.lidar_scale,
        "path_hint": cfg.path_hint,
    }
    if getattr(cfg, "map_pose", False):  # only when on: models saved before it load unchanged
        opts["map_pose"] = True
    if cfg.obstacle_tracks:
        opts["obstacle_tracks"] = cfg.obstacle_tracks
    if getattr(cfg, "action_lookahead", 0):  # discrete actions only: not in DDPG's config
        opts["action_lookahead"] = cfg.action_lookahead
        opts["lookahead_switch"] = cfg.lookahead_switch
        for name in ("lookahead_turnback", "lookahead_reflect"):
            if getattr(cfg, name):  # only when on: models saved before it load unchanged
                opts[name] = True
    if cfg.beams is not None:
        opts["beams"] = cfg.beams
    return opts


def training_seeds(seed: int, num_envs: int) -> list[int]:
    """One stream seed per training env, disjoint from small evaluation seeds in practice."""
    return [int(s) for s in np.random.SeedSequence([seed, 7]).generate_state(num_envs, np.uint64)]


@dataclass
class TrainResult:
    """What :func:`train` leaves behind."""

    out: Path
    global_step: int
    interrupted: bool
    final_eval: EpisodeBatch | None
    wall_time: float


def scenario_label(scenario: str | Scenario) -> str:
    return scenario if isinstance(scenario, str) else (scenario.source or scenario.name)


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
            rate schedule then follows the new total).
    """
    configure_small_networks()
    out = Path(out)
    label = scenario_label(scenario)
    state = None
    if resume:
        state = ckpt.load_resume(out, ckpt.CHECKPOINT_FORMAT, label)
        cfg = from_dict(state["config"], out / "checkpoint.pt")
    cfg = cfg or PPOConfig()
    if total_steps is not None:
        cfg = dataclasses.replace(cfg, total_steps=int(total_steps))
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    out.mkdir(parents=True, exist_ok=True)
    config_record = {"scenario": label, **cfg.to_dict()}
    (out / "config.yaml").write_text(yaml.safe_dump(config_record, sort_keys=False))

    sim_threads_before = set_sim_threads(cfg.sim_threads)  # restored at the end
    # -- environments and networks -------------------------------------------------------------
    envs = DecoNavVectorEnv(sc, cfg.num_envs, **env_options(cfg))
    envs.core.sim.seed(training_seeds(cfg.seed, cfg.num_envs))
    discrete = cfg.action_type == "discrete"
    obs_dim = int(envs.single_observation_space.shape[0])
    space = envs.single_action_space
    num_actions = int(space.n) if discrete else int(space.shape[0])
    torch.manual_seed(cfg.seed)
    agent = ActorCritic(obs_dim, num_actions, cfg)
    optimizer = torch.optim.Adam(agent.parameters(), lr=cfg.lr, eps=1e-5, fused=True)
    actor_params = [*agent.actor_body.parameters(), *agent.action_head.parameters()]
    if not discrete:
        actor_params.append(agent.log_std)
    gen = torch.Generator().manual_seed(cfg.seed)

    # -- rollout storage, preallocated ---------------------------------------------------------
    T, N = cfg.n_steps, cfg.num_envs
    obs_buf = torch.zeros((T, N, obs_dim))
    act_buf = torch.zeros((T, N), dtype=torch.long) if discrete else torch.zeros((T, N, 2))
    logp_buf = torch.zeros((T, N))
    rew_buf = torch.zeros((T, N))
    outcome_buf = torch.zeros((T, N))  # the goal / collision part of the reward, at terminals
    term_buf = torch.zeros((T, N), dtype=torch.bool)
    done_buf = torch.zeros((T, N), dtype=torch.bool)
    val_buf = torch.zeros((T, N))
    ca_val_buf = torch.zeros((T, N))
    trunc_val = torch.zeros((T, N))  # V(final obs) where truncated
    trunc_ca_val = torch.zeros((T, N))
    terms_sum = np.zeros(4)  # reward_base, progress, heading, clearance summed over the rollout

    iteration, global_step = 0, 0
    recent = collections.deque(maxlen=100)  # (return, outcome) of the latest episodes
    if state is None and cfg.init_model:
        ckpt.load_weights(agent, cfg.init_model, obs_dim, num_actions, "init_model")
    if state is not None:
        agent.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        gen.set_state(state["generator"])
        envs.reset()  # marks the env started; its state is then overwritten
        envs.core.set_state(ckpt.tensors_to_arrays(state["env"]))
        iteration, global_step = int(state["iteration"]), int(state["global_step"])
        recent.extend(tuple(x) for x in state["recent"])
        next_obs = torch.from_numpy(envs.core.obs.copy())
    else:
        next_obs = torch.from_numpy(envs.reset()[0])

    log = RunLog(out, cfg.tensorboard, iteration if state is not None else None, global_step)
    bar = Progress(cfg.total_steps, global_step, f"{cfg.algo} {label}", progress)
    eval_seeds = range(cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes)
    interrupted = StopSignal()
    start_time, start_step = time.perf_counter(), global_step
    wall_offset = float(state["wall_time"]) if state is not None else 0.0
    best_eval = float(state.get("best_eval", -1.0)) if state is not None else -1.0
    final_eval = None
    eval_optimal = None  # L* of the evaluation episodes, for the path-difference ratio

    def save_checkpoint() -> None:
        ckpt.save_atomic(
            {
                "format": ckpt.CHECKPOINT_FORMAT,
                "scenario": label,
                "config": cfg.to_dict(),
                "iteration": iteration,
                "global_step": global_step,
                "wall_time": wall_offset + time.perf_counter() - start_time,
                "model": agent.state_dict(),
                "optimizer": optimizer.state_dict(),
                "generator": gen.get_state(),
                "env": ckpt.arrays_to_tensors(envs.core.get_state()),
                "recent": [list(x) for x in recent],
                "best_eval": best_eval,
            },
            out / "checkpoint.pt",
        )

    # update_threads = 2: one worker thread for the critic's half of each minibatch step.
    pool = (
        ThreadPoolExecutor(
            1, "deconav-critic", initializer=torch.set_flush_denormal, initargs=(True,)
        )
        if cfg.update_threads == 2
        else None
    )
    calls = 0
    # Adam's second moments decay into denormals, which are 10x slower; restored afterwards
    # because the flag is process-wide.
    torch.set_flush_denormal(True)
    try:
        with interrupted:
            while global_step < cfg.total_steps:
                if interrupted.flag or (max_iterations is not None and calls >= max_iterations):
                    break
                calls += 1
                iteration += 1
                # Linear annealing to 0 at total_steps.
                frac = 1.0 - global_step / cfg.total_steps if cfg.anneal_lr else 1.0
                lr = cfg.lr * frac
                for group in optimizer.param_groups:
                    group["lr"] = lr

                # -- 1. rollout ------------------------------------------------------------
                t_rollout = time.perf_counter()
                ep_returns, ep_lengths, ep_outcomes = [], [], []
                terms_sum[:] = 0.0
                for t in range(T):
                    obs_buf[t] = next_obs
                    with torch.inference_mode():
                        head, _, _ = agent.policy(next_obs)
                        action, logp = agent.sample(head, gen)
                        v, v_ca = agent.values(next_obs)
                    act_buf[t] = action
                    logp_buf[t] = logp
                    val_buf[t] = v
                    if v_ca is not None:
                        ca_val_buf[t] = v_ca
                    obs_np, reward, term, trunc, info = envs.step(action.numpy())
                    next_obs = torch.from_numpy(obs_np)
                    rew_buf[t] = torch.from_numpy(reward * cfg.reward_scale)
                    term_buf[t] = torch.from_numpy(term)
                    done_buf[t] = torch.from_numpy(term | trunc)
                    outcome_buf[t] = torch.from_numpy(
                        np.where(term, info["reward_base"], 0.0) * cfg.reward_scale
                    )
                    terms_sum += [
                        info["reward_base"].sum(),
                        info["reward_progress"].sum(),
                        info["reward_heading"].sum(),
                        info["reward_clearance"].sum(),
                    ]
                    if trunc.any():
                        rows = np.flatnonzero(trunc)
                        with torch.no_grad():
                            fv, fv_ca = agent.values(torch.from_numpy(info["final_obs"][rows]))
                        trunc_val[t, rows] = fv
                        if fv_ca is not None:
                            trunc_ca_val[t, rows] = fv_ca
                    if "episode" in info:
                        rows = np.flatnonzero(info["_episode"])
                        ep = info["episode"]
                        ep_returns += ep["r"][rows].tolist()
                        ep_lengths += ep["l"][rows].tolist()
                        ep_outcomes += ep["outcome"][rows].tolist()
                global_step += T * N
                recent.extend(zip(ep_returns, ep_outcomes, strict=True))

                # -- 2. advantages ---------------------------------------------------------
                t_update = time.perf_counter()
                with torch.no_grad():
                    last_v, last_v_ca = agent.values(next_obs)
                trunc_mask = done_buf & ~term_buf
                next_val = torch.cat([val_buf[1:], last_v[None]])
                next_val = torch.where(trunc_mask, trunc_val, next_val)
                adv, ret = gae(
                    rew_buf, val_buf, next_val, term_buf, done_buf, cfg.gamma, cfg.gae_lambda
                )
                ca_ret = None
                if cfg.credit_assignment:
                    ca_rew = redistribute(
                        rew_buf, outcome_buf, term_buf, done_buf, cfg.ca_segments, cfg.gamma
                    )
                    next_ca = torch.cat([ca_val_buf[1:], last_v_ca[None]])
                    next_ca = torch.where(trunc_mask, trunc_ca_val, next_ca)
                    adv_ca, ca_ret = gae(
                        ca_rew, ca_val_buf, next_ca, term_buf, done_buf, cfg.gamma, cfg.gae_lambda
                    )
                    adv = mix_advantages(adv, adv_ca, cfg.ca_kappa, cfg.ca_lambda)

                # -- 3. update -------------------------------------------------------------
                b_obs = obs_buf.reshape(T * N, obs_dim)
                b_act = act_buf.reshape(T * N, *act_buf.shape[2:])
                b_logp, b_adv = logp_buf.reshape(-1), adv.reshape(-1)
                b_ret, b_val, b_rew = ret.reshape(-1), val_buf.reshape(-1), rew_buf.reshape(-1)
                b_ca_ret = ca_ret.reshape(-1) if ca_ret is not None else None
                b_ca_val = ca_val_buf.reshape(-1)
                stats = collections.defaultdict(list)
                epochs_done = 0
                stop = False
                for _ in range(cfg.update_epochs):
                    perm = torch.randperm(T * N, generator=gen)
                    for lo in range(0, T * N, cfg.minibatch_size):
                        mb = perm[lo : lo + cfg.minibatch_size]
                        # index_select: 3x faster than b_obs[mb] here, the same copy.
                        mb_obs, mb_act, mb_logp, mb_adv, mb_ret, mb_val = (
                            x.index_select(0, mb)
                            for x in (b_obs, b_act, b_logp, b_adv, b_ret, b_val)
                        )
                        mb_ca = (
                            (b_ca_ret[mb], b_ca_val[mb]) if b_ca_ret is not None else (None, None)
                        )
                        optimizer.zero_grad(set_to_none=True)

                        # The critic's half runs beside the actor's (update_threads = 2): the
                        # two networks share no parameters, so every gradient is bitwise the
                        # one of a single thread; only the clipping and Adam below need both.
                        critic_args = (agent, mb_obs, mb_ret, mb_val, *mb_ca, cfg)
                        critic = pool.submit(_critic_backward, *critic_args) if pool else None
                        head, h, aux = agent.policy(mb_obs)
                        if cfg.norm_adv:
                            mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
                        # The clipped surrogate, the mean entropy, and two statistics: the k3
                        # estimate of KL(old || new) and the fraction of ratios clipped.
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
                            if critic is not None:
                                critic.result()  # its gradients are discarded with this step
                            stop = True
                            break
                        aux_loss = torch.zeros(())
                        if cfg.aux:
                            mean, logvar = agent.aux_for_actions(h, aux, mb_act)
                            aux_loss = gaussian_nll(mean, logvar, b_rew[mb], cfg.aux_beta)
                        (pg_loss - cfg.ent_coef * ent + cfg.aux_coef * aux_loss).backward()
                        v_loss, ca_loss = (
                            critic.result() if critic else _critic_backward(*critic_args)
                        )
                        loss = (
                            pg_loss.detach()
                            - cfg.ent_coef * ent.detach()
                            + cfg.vf_coef * (v_loss + ca_loss)
                            + cfg.aux_coef * aux_loss.detach()
                        )
                        if global_step <= cfg.actor_frozen_steps:
                            for p in actor_params:
                                p.grad = None
                        torch.nn.utils.clip_grad_norm_(agent.parameters(), cfg.max_grad_norm)
                        optimizer.step()
                        for k, x in (
                            ("loss", loss), ("policy_loss", pg_loss), ("value_loss", v_loss),
                            ("ca_value_loss", ca_loss), ("aux_loss", aux_loss), ("entropy", ent),
                            ("approx_kl", approx_kl), ("clip_fraction", clip_frac),
                        ):  # fmt: skip
                            stats[k].append(float(x.detach()))
                    if stop:
                        break
                    epochs_done += 1

                # -- 4. log, evaluate, checkpoint ------------------------------------------
                now = time.perf_counter()
                elapsed = now - start_time
                var_ret = float(b_ret.var())
                row: dict[str, Any] = {
                    "iteration": iteration,
                    "global_step": global_step,
                    "wall_time": wall_offset + elapsed,
                    "steps_per_second": (global_step - start_step) / max(elapsed, 1e-9),
                    "lr": lr,
                    "rollout_seconds": t_update - t_rollout,
                    "update_seconds": now - t_update,
                    "epochs_done": epochs_done,
                    "explained_variance": (
                        1.0 - float((b_ret - b_val).var()) / var_ret
                        if var_ret > 0
                        else float("nan")
                    ),
                    **{k: float(np.mean(v)) for k, v in stats.items()},
                    **episode_row(ep_returns, ep_lengths, ep_outcomes),
                    **dict(
                        zip(
                            (
                                "reward_base",
                                "reward_progress",
                                "reward_heading",
                                "reward_clearance",
                            ),
                            (terms_sum / (T * N)).tolist(),
                            strict=True,
                        )
                    ),
                }
                finished = global_step >= cfg.total_steps
                before = global_step - T * N
                if finished or crossed(before, global_step, cfg.eval_every):
                    final_eval = evaluate(agent, sc, cfg, eval_seeds)
                    if eval_optimal is None:  # the same seeded episodes every time
                        eval_optimal = optimal_lengths(sc, final_eval)
                    row.update(eval_row(final_eval, eval_optimal))
                    if final_eval.rate(SUCCESS) > best_eval:  # keep the best evaluated policy
                        best_eval = final_eval.rate(SUCCESS)
                        save_model(
                            agent, cfg, label, obs_dim, num_actions,
                            out / "best.pt", {"global_step": global_step, "eval_success": best_eval},
                        )  # fmt: skip
                    bar.message(
                        f"step {global_step:,}: eval success {final_eval.rate(SUCCESS):.0%} "
                        f"collision {final_eval.rate(COLLISION):.0%} "
                        f"timeout {final_eval.rate(TIMEOUT):.0%} ({len(eval_seeds)} episodes)"
                    )
                log.write(row)
                bar.update(global_step, status_text(row, recent))
                if finished or crossed(before, global_step, cfg.checkpoint_every):
                    save_checkpoint()
            if global_step < cfg.total_steps:  # interrupted or max_iterations reached
                save_checkpoint()
    finally:
        if pool is not None:
            pool.shutdown()
        torch.set_flush_denormal(False)
        set_sim_threads(sim_threads_before)
        bar.close()
        log.close()

    save_model(agent, cfg, label, obs_dim, num_actions, out / "model.pt")
    return TrainResult(
        out,
        global_step,
        interrupted.flag,
        final_eval,
        wall_offset + time.perf_counter() - start_time,
    )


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


def evaluate(
    agent: ActorCritic, scenario: Scenario, cfg: PPOConfig, seeds, greedy: bool = True
) -> EpisodeBatch:
    """Run the policy (greedy by default) on one seeded episode per seed."""

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            head, _, _ = agent.policy(torch.from_numpy(obs))
            a = agent.greedy(head) if greedy else agent.sample(head)[0]
        return a.numpy()

    return run_seeded_episodes(scenario, act, seeds, **env_options(cfg))


def save_model(
    agent,
    cfg: PPOConfig,
    scenario: str,
    obs_dim: int,
    num_actions: int,
    path: Path,
    extra: dict | None = None,
):
    """The policy alone, for evaluation, rendering and export (``extra``: plain values)."""
    ckpt.save_atomic(
        {
            "format": ckpt.MODEL_FORMAT,
            "scenario": scenario,
            "config": cfg.to_dict(),
            "obs_dim": obs_dim,
            "num_actions": num_actions,
            "model": agent.state_dict(),
            **(extra or {}),
        },
        path,
    )
