"""GAE, the credit-assignment redistribution of PPO-SC, the AF mix and the auxiliary loss.

All functions take rollout-shaped tensors ``(T, N)``: T steps of N environments.
"""

from __future__ import annotations

import torch


def gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    terminated: torch.Tensor,
    dones: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation; returns ``(advantages, returns)``.

    Args:
        rewards, values: ``r_t`` and ``V(s_t)``.
        next_values: ``V`` of the state after step t: ``V(s_{t+1})``, or of the episode's final
            observation where the episode was truncated at t (the step limit is not terminal,
            so its future is bootstrapped).
        terminated: the episode ended at t in a terminal state (no bootstrap).
        dones: terminated or truncated at t (the recursion does not cross it).
    """
    not_term = 1.0 - terminated.to(rewards.dtype)
    not_done = 1.0 - dones.to(rewards.dtype)
    deltas = rewards + gamma * not_term * next_values - values
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(rewards[0])
    for t in range(rewards.shape[0] - 1, -1, -1):
        last = deltas[t] + gamma * lam * not_done[t] * last
        adv[t] = last
    return adv, adv + values


def segment_bounds(length: int, segments: int) -> list[tuple[int, int]]:
    """The non-empty segments ``[start, end)`` of a fragment of ``length`` steps (eq. 16).

    Segment length P = max(1, round(length / segments)) (halves round up); the last segment takes
    the remainder; segments that would start past the end are dropped.
    """
    p = max(1, int(length / segments + 0.5))
    bounds = []
    for k in range(segments):
        start = k * p
        end = length if k == segments - 1 else min((k + 1) * p, length)
        if start < end:
            bounds.append((start, end))
    return bounds


def redistribute_fragment(
    rewards: torch.Tensor, outcome: float, segments: int, gamma: float
) -> torch.Tensor:
    """Spread the outcome reward of a terminal fragment over its segments (design section 3).

    ``rewards[-1]`` contains ``outcome`` (the goal bonus or the collision penalty). Segment k of
    the K non-empty ones (k = 1..K, K last) receives the share
    ``w_k = gamma^(P (K - k)) / sum_j gamma^(P (K - j))``; earlier segments get their share spread
    evenly over their steps, the last segment's share stays on the terminal step. So the
    undiscounted return is unchanged, and one segment (N = 1) changes nothing.
    """
    bounds = segment_bounds(len(rewards), segments)
    k = len(bounds)
    p = bounds[0][1] - bounds[0][0]
    weights = torch.tensor([gamma ** (p * (k - 1 - j)) for j in range(k)], dtype=rewards.dtype)
    weights = weights / weights.sum()
    out = rewards.clone()
    out[-1] -= outcome * (1.0 - weights[-1])
    for (start, end), w in zip(bounds[:-1], weights[:-1], strict=True):
        out[start:end] += outcome * w / (end - start)
    return out


def redistribute(
    rewards: torch.Tensor,
    outcome: torch.Tensor,
    terminated: torch.Tensor,
    dones: torch.Tensor,
    segments: int,
    gamma: float,
) -> torch.Tensor:
    """Redistributed rewards of a rollout ``(T, N)``.

    Each column is cut into episode fragments at ``dones``; a fragment that ends in a terminal
    state has its last step's ``outcome`` reward spread by :func:`redistribute_fragment`.
    Fragments cut by truncation or by the end of the rollout are left as they are: their bootstrap
    value carries the future.
    """
    out = rewards.clone()
    t_len, n = rewards.shape
    ends = dones.clone()
    ends[-1] = True
    for i in range(n):
        start = 0
        for end in torch.nonzero(ends[:, i]).flatten().tolist():
            if terminated[end, i]:
                out[start : end + 1, i] = redistribute_fragment(
                    rewards[start : end + 1, i], float(outcome[end, i]), segments, gamma
                )
            start = end + 1
    return out


def mix_advantages(
    adv_old: torch.Tensor, adv_new: torch.Tensor, kappa: float, lam: float
) -> torch.Tensor:
    """Eq. 17: AF = kappa * AF_old + lambda * AF_new."""
    return kappa * adv_old + lam * adv_new


def gaussian_nll(
    mean: torch.Tensor, logvar: torch.Tensor, target: torch.Tensor, beta: float = 0.0
) -> torch.Tensor:
    """Eq. 19: mean over j of (h_j - r_j)^2 / (2 v_j^2) + 0.5 log v_j^2, with logvar = log v^2.

    ``beta > 0`` weights each term by the detached ``(v_j^2)^beta`` (beta-NLL, Seitzer et al.
    2022): the same minimiser, but a rare large reward (a collision) in a state predicted with a
    small variance no longer produces a gradient of size error / v^2 that swamps the policy's.
    ``beta = 0`` is eq. 19 exactly.
    """
    nll = (mean - target).pow(2) * torch.exp(-logvar) * 0.5 + 0.5 * logvar
    if beta:
        nll = nll * torch.exp(beta * logvar).detach()
    return nll.mean()
