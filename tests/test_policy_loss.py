"""The fused categorical PPO loss against the same loss written with torch operations."""

from __future__ import annotations

import math

import pytest
import torch

from deconav.agents.networks import log_softmax
from deconav.agents.policy_loss import categorical_clipped_surrogate, clipped_surrogate


def torch_loss(logits, actions, old_logp, adv, clip):
    """The textbook expression: log-softmax, gather, entropy, then the clipped surrogate."""
    logp_all = log_softmax(logits)
    logp = logp_all.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    entropy = -(logp_all.exp() * logp_all).sum(-1)
    return clipped_surrogate(logp, entropy, old_logp, adv, clip)


def minibatch(n=2048, k=15, seed=0, scale=2.0, dtype=torch.float32):
    """Random logits, actions, old log-probabilities a little off the current ones (so ratios
    fall inside and on both sides of the clip range), some rows with a ratio of exactly 1 (a
    tie of the two sides of the maximum) and some zero advantages."""
    g = torch.Generator().manual_seed(seed)
    logits = (torch.randn(n, k, generator=g) * scale).to(dtype)
    actions = torch.randint(0, k, (n,), generator=g)
    nudged = logits + 0.4 * torch.randn(n, k, generator=g).to(dtype)
    old = log_softmax(nudged).gather(-1, actions[:, None]).squeeze(-1)
    old[: n // 10] = log_softmax(logits[: n // 10]).gather(-1, actions[: n // 10, None])[:, 0]
    adv = torch.randn(n, generator=g).to(dtype)
    adv[n // 10 : n // 10 + 20] = 0.0
    return logits, actions, old, adv


def loss_and_grad(fn, logits, actions, old, adv, clip, ent_coef=0.01):
    z = logits.clone().requires_grad_()
    pg, ent, kl, clip_frac = fn(z, actions, old, adv, clip)
    (pg - ent_coef * ent).backward()
    return [x.item() for x in (pg, ent, kl, clip_frac)], z.grad


@pytest.mark.parametrize("clip", [0.2, 0.05])
@pytest.mark.parametrize("seed", [0, 1])
def test_fused_loss_and_gradient_equal_the_torch_expression(clip, seed):
    data = minibatch(seed=seed)
    ours, g_ours = loss_and_grad(categorical_clipped_surrogate, *data, clip)
    ref, g_ref = loss_and_grad(torch_loss, *data, clip)
    # Both sides of the clip range and the inside are exercised.
    assert 0.1 < ref[3] < 0.9
    assert ours[:3] == pytest.approx(ref[:3], rel=1e-5, abs=1e-7)
    assert ours[3] == ref[3]  # the same rows counted as clipped
    scale = g_ref.abs().max().item()
    assert (g_ours - g_ref).abs().max().item() < 1e-5 * scale


def test_fused_gradient_passes_gradcheck_in_float64():
    """Finite differences, away from the kinks of the clip (no row near 1 +- c)."""
    logits, actions, old, adv = minibatch(n=40, k=6, seed=3, dtype=torch.float64)
    old = old.detach()
    with torch.no_grad():
        r = (log_softmax(logits).gather(-1, actions[:, None])[:, 0] - old).exp()
    keep = ((r - 0.8).abs() > 1e-3) & ((r - 1.2).abs() > 1e-3) & ((r - 1).abs() > 1e-3)
    logits, actions, old, adv = logits[keep], actions[keep], old[keep], adv[keep]

    def f(z):
        pg, ent, _, _ = categorical_clipped_surrogate(z, actions, old, adv, 0.2)
        return pg - 0.3 * ent

    assert torch.autograd.gradcheck(f, (logits.clone().requires_grad_(),), eps=1e-6, atol=1e-7)


def test_fused_ties_split_the_gradient_as_torch_max_does():
    """Inside the clip range the two sides of the maximum are equal and torch gives each half
    of the gradient (together the full -A); so too for a zero advantage outside it."""
    logits = torch.tensor([[0.0, 1.0, -1.0], [2.0, 0.0, 0.0]])
    actions = torch.tensor([1, 0])
    old = torch.tensor([-3.0, -0.05])  # ratios about 13 and 0.9: outside and inside
    adv = torch.tensor([0.0, 1.5])
    ours, g_ours = loss_and_grad(categorical_clipped_surrogate, logits, actions, old, adv, 0.2)
    ref, g_ref = loss_and_grad(torch_loss, logits, actions, old, adv, 0.2)
    assert ours == pytest.approx(ref, rel=1e-6)
    assert torch.allclose(g_ours, g_ref, atol=1e-7)


def test_fused_loss_is_stable_for_large_logits_and_keeps_nan():
    logits = torch.tensor([[80.0, -80.0, 0.0], [-1e4, 1e4, 3.0]])
    actions = torch.tensor([0, 1])
    old = torch.tensor([-0.1, -0.1])
    adv = torch.tensor([1.0, -1.0])
    ours, grad = loss_and_grad(categorical_clipped_surrogate, logits, actions, old, adv, 0.2)
    ref, g_ref = loss_and_grad(torch_loss, logits, actions, old, adv, 0.2)
    assert all(math.isfinite(x) for x in ours) and torch.isfinite(grad).all()
    assert ours == pytest.approx(ref, rel=1e-5, abs=1e-7)
    assert torch.allclose(grad, g_ref, atol=1e-7)
    bad = logits.clone()
    bad[0, 1] = math.nan
    pg, ent, kl, _ = categorical_clipped_surrogate(bad, actions, old, adv, 0.2)
    assert math.isnan(pg.item()) and math.isnan(ent.item())  # a diverged policy looks diverged


def test_fused_statistics_carry_no_gradient():
    logits, actions, old, adv = minibatch(n=64)
    pg, ent, kl, clip_frac = categorical_clipped_surrogate(
        logits.requires_grad_(), actions, old, adv, 0.2
    )
    assert pg.requires_grad and ent.requires_grad
    assert not kl.requires_grad and not clip_frac.requires_grad
    assert pg.dtype == ent.dtype == torch.float32 and pg.shape == ()
