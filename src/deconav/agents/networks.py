"""Fully connected actor and critic (eq. 7-9), with the optional CACritic and auxiliary heads.

Actor: obs -> hidden layers -> features h. Discrete: logits over the actions; continuous: the
mean of a Gaussian with a state-independent log-std. With the auxiliary model (PPO-SA) two heads on
h predict the immediate reward's mean and log-variance per action; with ``aux_to_policy`` the
detached predictions join h at the action head (the paper's "reference for the next decision").

Critic: a separate network obs -> hidden layers -> V_eta(s), plus V_phi(s), the CACritic head that
learns the redistributed returns of PPO-SC.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from deconav.agents.activations import FastTanh
from deconav.agents.config import PPOConfig

#: Hidden activations by name: ours (the compiled tanh) and the exact one SB3 builds.
_ACTIVATIONS = {"tanh": (FastTanh, nn.Tanh), "relu": (nn.ReLU, nn.ReLU), "elu": (nn.ELU, nn.ELU)}


def activation(name: str, exact: bool = False) -> type[nn.Module]:
    """The module class of the activation ``name``; ``exact`` gives ``nn.Tanh`` for tanh (as
    SB3 builds its networks) instead of :class:`~deconav.agents.activations.FastTanh`."""
    return _ACTIVATIONS[name][int(exact)]


class HeadLinear(nn.Linear):
    """``nn.Linear`` that multiplies with its output padded to a multiple of 8 rows.

    MKL's single-precision product is twice as slow for 15 outputs (the discrete action head) as
    for 16: 0.40 against 0.19 ms for 2048 x 128 inputs (2026-12-17, AMD EPYC Zen 3). The padding
    rows are zeros made at each call, so parameters and state dicts are those of ``nn.Linear``.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n = self.out_features
        pad = -n % 8
        if n < 8 or pad == 0:
            return super().forward(x)
        w = torch.cat([self.weight, self.weight.new_zeros(pad, self.in_features)])
        b = torch.cat([self.bias, self.bias.new_zeros(pad)])
        return nn.functional.linear(x, w, b)[..., :n]


def _layer(n_in: int, n_out: int, std: float = math.sqrt(2.0), head: bool = False) -> nn.Linear:
    """Orthogonal weights, zero bias (the usual PPO initialisation)."""
    layer = HeadLinear(n_in, n_out) if head else nn.Linear(n_in, n_out)
    nn.init.orthogonal_(layer.weight, std)
    nn.init.zeros_(layer.bias)
    return layer


def mlp(n_in: int, sizes: list[int], name: str) -> nn.Sequential:
    """Hidden layers of activation ``name`` only; the heads are added by the owner."""
    layers: list[nn.Module] = []
    for n_out in sizes:
        layers += [_layer(n_in, n_out), activation(name)()]
        n_in = n_out
    return nn.Sequential(*layers)


def sb3_actor(obs_dim: int, action_dim: int, sizes: list[int], name: str) -> nn.Sequential:
    """The actor as SB3 builds it (``create_mlp(..., squash_output=True)``: linear layers with
    the activation between them and tanh at the end), so SB3's ``actor.mu`` state dict loads."""
    layers: list[nn.Module] = []
    last = obs_dim
    for width in sizes:
        layers += [nn.Linear(last, width), activation(name, exact=True)()]
        last = width
    layers += [nn.Linear(last, action_dim), nn.Tanh()]
    return nn.Sequential(*layers)


def log_softmax(logits: torch.Tensor) -> torch.Tensor:
    """``torch.log_softmax`` over the last axis, written so: 3x faster for 15 actions on CPU."""
    return logits - logits.logsumexp(-1, keepdim=True)


def categorical_sample(probs: torch.Tensor, generator: torch.Generator | None = None):
    """One action per row of ``probs`` (rows sum to 1) by inverting the cumulative sum.

    Six times cheaper than ``torch.multinomial`` for 256 x 15 on CPU (28 against 180 us), the
    sampling step of every rollout. Action k is drawn when ``cdf[k-1] <= u < cdf[k]``, so an
    action of probability zero is never drawn.
    """
    cdf = probs.cumsum(-1)
    u = torch.rand(probs.shape[:-1] + (1,), generator=generator, dtype=probs.dtype)
    actions = torch.searchsorted(cdf, u * cdf[..., -1:], right=True).squeeze(-1)
    return actions.clamp_(max=probs.shape[-1] - 1)


class ActorCritic(nn.Module):
    """The policy and value networks of one PPO-family agent.

    Args:
        obs_dim: observation size.
        num_actions: discrete actions (or 2 for continuous: v, w).
        cfg: hidden sizes, activation, and which extensions are on.
    """

    def __init__(self, obs_dim: int, num_actions: int, cfg: PPOConfig):
        super().__init__()
        self.discrete = cfg.env.action_type == "discrete"
        self.aux = cfg.aux
        self.aux_to_policy = cfg.aux and cfg.aux_to_policy
        self.logvar_range = (cfg.aux_logvar_min, cfg.aux_logvar_max)
        self.aux_feature_grad = cfg.aux_feature_grad
        self.num_actions = num_actions
        width = cfg.hidden_sizes[-1]

        self.actor_body = mlp(obs_dim, cfg.hidden_sizes, cfg.activation)
        if self.aux:
            # Discrete: (mean, log-variance) per action from h; continuous: from (h, action).
            n_in = width if self.discrete else width + num_actions
            n_out = 2 * num_actions if self.discrete else 2
            self.aux_head = _layer(n_in, n_out, std=0.01, head=True)
        head_in = width + (2 * num_actions if self.aux_to_policy else 0)
        self.action_head = _layer(head_in, num_actions, std=0.01, head=True)
        if not self.discrete:
            self.log_std = nn.Parameter(torch.full((num_actions,), float(cfg.init_log_std)))

        self.critic_body = mlp(obs_dim, cfg.hidden_sizes, cfg.activation)
        self.value_head = _layer(width, 1, std=1.0)
        self.ca_value_head = _layer(width, 1, std=1.0) if cfg.credit_assignment else None

    # -- critic --------------------------------------------------------------------------------

    def values(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``(V_eta(s), V_phi(s))``; the second is None without credit assignment."""
        z = self.critic_body(obs)
        v = self.value_head(z).squeeze(-1)
        v_ca = self.ca_value_head(z).squeeze(-1) if self.ca_value_head is not None else None
        return v, v_ca

    # -- actor ---------------------------------------------------------------------------------

    def aux_predictions(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Discrete: predicted reward mean and log-variance of every action, each ``(n, A)``."""
        out = self.aux_head(h)
        mean, logvar = out[..., : self.num_actions], out[..., self.num_actions :]
        return mean, logvar.clamp(*self.logvar_range)

    def policy(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, tuple | None]:
        """``(head output, features h, aux predictions or None)``.

        The head output is the logits (discrete) or the Gaussian mean (continuous).
        """
        h = self.actor_body(obs)
        aux = None
        if self.aux and self.discrete:
            g = self.aux_feature_grad  # how much of the auxiliary loss reaches the actor body
            h_aux = h if g == 1.0 else h * g + h.detach() * (1.0 - g)
            aux = self.aux_predictions(h_aux)
        if self.aux_to_policy:
            mean, logvar = aux
            x = torch.cat([h, mean.detach(), (0.5 * logvar.detach()).exp()], dim=-1)
        else:
            x = h
        return self.action_head(x), h, aux

    def aux_for_actions(
        self, h: torch.Tensor, aux: tuple | None, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Predicted reward mean and log-variance of the actions taken, each ``(n,)``."""
        if self.discrete:
            mean, logvar = aux
            idx = actions.long().unsqueeze(-1)
            return mean.gather(-1, idx).squeeze(-1), logvar.gather(-1, idx).squeeze(-1)
        out = self.aux_head(torch.cat([h, actions], dim=-1))
        return out[..., 0], out[..., 1].clamp(*self.logvar_range)

    def log_prob_entropy(
        self, head: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Log-probability of ``actions`` and the policy's entropy, per row."""
        if self.discrete:
            logp_all = log_softmax(head)
            logp = logp_all.gather(-1, actions.long().unsqueeze(-1)).squeeze(-1)
            entropy = -(logp_all.exp() * logp_all).sum(-1)
            return logp, entropy
        log_std = self.log_std.expand_as(head)
        z = (actions - head) / log_std.exp()
        logp = (-0.5 * z.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        entropy = (0.5 + 0.5 * math.log(2 * math.pi) + log_std).sum(-1)
        return logp, entropy

    def sample(self, head: torch.Tensor, generator: torch.Generator | None = None):
        """A sampled action per row and its log-probability."""
        if self.discrete:
            logp_all = log_softmax(head)
            actions = categorical_sample(logp_all.exp(), generator)
            return actions, logp_all.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
        noise = torch.randn(head.shape, generator=generator)
        actions = head + self.log_std.exp() * noise
        logp, _ = self.log_prob_entropy(head, actions)
        return actions, logp

    def greedy(self, head: torch.Tensor) -> torch.Tensor:
        """The most likely action (discrete) or the mean (continuous), clipped to [-1, 1]."""
        if self.discrete:
            return head.argmax(-1)
        return head.clamp(-1.0, 1.0)
