"""Time one PPO minibatch step (forward, backward, gradient clipping, Adam) of our actor-critic
beside the same network built from plain torch layers (``nn.Tanh``, ``nn.Linear`` heads, as
Stable-Baselines3 builds it) with the loss written in torch operations, and ours with the
critic's half of the step in a second thread (the trainer's ``update_threads = 2``), with our
compiled policy loss and with the torch one, alternated in one process.

    python benchmarks/update_step.py [--rows 1024 2048] [--repeats 7] [--json out.json]

Prints the median milliseconds per step of each and the ratios. The loss is PPO-S's: clipped
surrogate, entropy and value loss over random observations, actions and advantages.
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import time
from concurrent.futures import ThreadPoolExecutor

import torch
from torch import nn

from deconav.agents.activations import FastTanh
from deconav.agents.config import PPOConfig
from deconav.agents.cpu import configure_small_networks
from deconav.agents.networks import ActorCritic, HeadLinear
from deconav.agents.policy_loss import categorical_clipped_surrogate, clipped_surrogate
from deconav.bench.sim import cpu_model


def plain_twin(agent: ActorCritic) -> ActorCritic:
    """A copy of ``agent`` with torch's tanh and plain ``nn.Linear`` heads."""
    twin = copy.deepcopy(agent)
    for module in list(twin.modules()):
        for name, child in list(module.named_children()):
            if isinstance(child, FastTanh):
                setattr(module, name, nn.Tanh())
            elif isinstance(child, HeadLinear):
                plain = nn.Linear(child.in_features, child.out_features)
                plain.load_state_dict(child.state_dict())
                setattr(module, name, plain)
    return twin


def step_time(
    agent: ActorCritic,
    rows: int,
    steps: int = 40,
    repeats: int = 7,
    pool: ThreadPoolExecutor | None = None,
    fused: bool = True,
) -> float:
    """Median milliseconds of one minibatch step over ``repeats`` timings of ``steps`` steps;
    with ``pool``, the critic's forward and backward run there beside the actor's; ``fused``:
    the policy loss is the trainer's compiled one, else the same written with torch ops."""
    opt = torch.optim.Adam(agent.parameters(), lr=3e-4, eps=1e-5, fused=True)
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(rows, 30, generator=g)
    act = torch.randint(0, 15, (rows,), generator=g)
    old_logp = torch.randn(rows, generator=g) - 3
    adv, ret = torch.randn(rows, generator=g), torch.randn(rows, generator=g)

    def critic() -> None:
        v, _ = agent.values(obs)
        (0.5 * ((v - ret) ** 2).mean()).backward()

    def step() -> None:
        opt.zero_grad(set_to_none=True)
        beside = pool.submit(critic) if pool is not None else None
        head, _, _ = agent.policy(obs)
        if fused:  # as the trainer computes it
            pg, ent, _, _ = categorical_clipped_surrogate(head, act, old_logp, adv, 0.2)
        else:  # the torch expression
            logp, entropy = agent.log_prob_entropy(head, act)
            pg, ent, _, _ = clipped_surrogate(logp, entropy, old_logp, adv, 0.2)
        (pg - 0.01 * ent).backward()
        if beside is not None:
            beside.result()
        else:
            critic()
        nn.utils.clip_grad_norm_(agent.parameters(), 0.5)
        opt.step()

    for _ in range(10):
        step()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        times.append((time.perf_counter() - t0) / steps * 1e3)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, nargs="+", default=[1024, 2048])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args()
    configure_small_networks()
    agent = ActorCritic(30, 15, PPOConfig())  # PPO-S's 128-128 tanh actor and critic
    twin = plain_twin(agent)
    res = {"cpu": cpu_model(), "date": time.strftime("%Y-%m-%d %H:%M"), "rows": {}}
    pool = ThreadPoolExecutor(1, initializer=torch.set_flush_denormal, initargs=(True,))
    torch.set_flush_denormal(True)  # as the trainer
    for rows in args.rows:
        ours, plain, split, torch_loss = [], [], [], []
        for _ in range(3):  # alternated, so all see the same machine load
            ours.append(step_time(agent, rows, repeats=args.repeats))
            plain.append(step_time(twin, rows, repeats=args.repeats, fused=False))
            split.append(step_time(agent, rows, repeats=args.repeats, pool=pool))
            torch_loss.append(step_time(agent, rows, repeats=args.repeats, pool=pool, fused=False))
        o, p = statistics.median(ours), statistics.median(plain)
        s, t = statistics.median(split), statistics.median(torch_loss)
        res["rows"][rows] = {
            "ours_ms": o,
            "plain_torch_ms": p,
            "ours_update_threads_2_ms": s,
            "ours_update_threads_2_torch_loss_ms": t,
            "speedup": p / o,
            "speedup_update_threads_2": o / s,
        }
        print(
            f"{rows:5d} rows: ours {o:6.2f} ms, plain torch layers and loss {p:6.2f} ms "
            f"({p / o:.2f}x); critic beside actor {s:6.2f} ms ({o / s:.2f}x ours), "
            f"the same with the torch loss {t:6.2f} ms"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
