"""PPO's clipped surrogate and entropy for a categorical policy, fused into one compiled pass.

Written with torch operations the discrete policy loss is about thirty small operations forward
and as many backward (log-softmax, gather, ratio, clipping, entropy and the early-stop
statistics). For a 2048-row minibatch with 15 actions, dispatch and autograd bookkeeping cost
more than the arithmetic: 0.80 ms forward and backward, against 0.41 ms for
:func:`categorical_clipped_surrogate`, which makes two compiled passes over the rows (one each
way, releasing the GIL) around NumPy's vectorised exp (2026-12-18, AMD EPYC Zen 3). It matters
because the actor's half of a minibatch step is the longer one with ``update_threads = 2``.

Per row i with logits z_i, action a_i, old log-probability l_i and (normalised) advantage A_i:

    log p_i = z_i - logsumexp(z_i)          r_i = exp(log p_i[a_i] - l_i)
    pg_i    = max(-A_i r_i, -A_i clip(r_i, 1 - c, 1 + c))
    H_i     = -sum_j p_ij log p_ij

It returns ``mean(pg_i)`` and ``mean(H_i)`` (both differentiable in the logits) and, without
gradient, the k3 estimate of the KL divergence ``mean((r_i - 1) - log r_i)`` and the fraction of
rows with ``|r_i - 1| > c``. The gradient is the one autograd gives the torch expression, ties of
the maximum included (each side gets half, as ``torch.max``'s backward does). The exponentials
are float32 and the rest float64, so values agree with the torch expression to float32
rounding, not bitwise (`tests/test_policy_loss.py`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import torch

# Reassociation lets the compiler reorder the row sums (15 % faster); no "nnan" or "ninf", so a
# diverged policy stays NaN.
_MATH = {"nsz", "arcp", "contract", "reassoc"}


@nb.njit(cache=True, nogil=True, boundscheck=False, fastmath=_MATH)
def _shift(z, out):
    """``out = z - max(z)`` per row (so that the exponentials cannot overflow)."""
    n, k = z.shape
    for i in range(n):
        m = z[i, 0]
        for j in range(1, k):
            m = max(m, z[i, j])
        for j in range(k):
            out[i, j] = z[i, j] - m


@nb.njit(cache=True, nogil=True, boundscheck=False, fastmath=_MATH)
def _forward(shifted, e, actions, old_logp, adv, clip, logp_out, probs_out, row_out, sums):
    """From the shifted logits and their exponentials ``e``, fill log-probabilities,
    probabilities and per row (entropy, d pg / d log p[a]); ``sums`` gets the totals of pg,
    entropy, k3 and clipped rows."""
    n, k = shifted.shape
    pg_sum = ent_sum = kl_sum = clipped = 0.0
    for i in range(n):
        s = 0.0
        for j in range(k):
            s += e[i, j]
        log_s, inv_s = math.log(s), 1.0 / s
        ent = 0.0
        for j in range(k):
            lp = shifted[i, j] - log_s  # log p = z - logsumexp(z)
            p = e[i, j] * inv_s
            logp_out[i, j] = lp
            probs_out[i, j] = p
            ent -= p * lp
        logratio = logp_out[i, actions[i]] - old_logp[i]
        r = math.exp(logratio)
        a = float(adv[i])
        rc = min(max(r, 1.0 - clip), 1.0 + clip)
        unclipped, clipped_side = -a * r, -a * rc
        inside = 1.0 if 1.0 - clip <= r <= 1.0 + clip else 0.0
        # d max(u, v) / d r as torch.max's backward: the larger side's derivative, half each on
        # a tie; the clipped side's derivative is -a where the clamp lets r through, else 0.
        if unclipped > clipped_side:
            d_ratio = -a
        elif unclipped < clipped_side:
            d_ratio = -a * inside
        else:
            d_ratio = -0.5 * a * (1.0 + inside)
        row_out[i, 0] = ent
        row_out[i, 1] = d_ratio * r  # chain rule through r = exp(log p[a] - l)
        pg_sum += max(unclipped, clipped_side)
        ent_sum += ent
        kl_sum += (r - 1.0) - logratio
        if abs(r - 1.0) > clip:
            clipped += 1.0
    sums[0], sums[1], sums[2], sums[3] = pg_sum, ent_sum, kl_sum, clipped


@nb.njit(cache=True, nogil=True, boundscheck=False, fastmath=_MATH)
def _backward(logp, probs, row, actions, g_pg, g_ent, grad_out):
    """d(g_pg * mean pg + g_ent * mean H) / d logits."""
    n, k = logp.shape
    g_pg, g_ent = g_pg / n, g_ent / n
    for i in range(n):
        w, ent = g_pg * row[i, 1], row[i, 0]
        for j in range(k):
            p = probs[i, j]
            grad_out[i, j] = -w * p - g_ent * p * (logp[i, j] + ent)
        grad_out[i, actions[i]] += w


class _ClippedSurrogate(torch.autograd.Function):
    @staticmethod
    def forward(ctx, logits, actions, old_logp, adv, clip):
        z = logits.detach().contiguous().numpy()
        n, k = z.shape
        act = actions.detach().contiguous().numpy()
        shifted = np.empty_like(z)
        _shift(z, shifted)
        e = np.exp(shifted)  # NumPy's SIMD exp: the one step a compiled loop does not vectorise
        logp, probs = np.empty((n, k)), np.empty((n, k))
        row, sums = np.empty((n, 2)), np.empty(4)
        old, a = old_logp.detach().contiguous().numpy(), adv.detach().contiguous().numpy()
        _forward(shifted, e, act, old, a, float(clip), logp, probs, row, sums)
        ctx.saved = (logp, probs, row, act, z.dtype)
        out = tuple(torch.tensor(x / n, dtype=logits.dtype) for x in sums)
        ctx.mark_non_differentiable(out[2], out[3])
        return out

    @staticmethod
    def backward(ctx, g_pg, g_ent, _g_kl, _g_clipped):
        logp, probs, row, act, dtype = ctx.saved
        grad = np.empty(logp.shape, dtype=dtype)
        _backward(logp, probs, row, act, float(g_pg), float(g_ent), grad)
        return torch.from_numpy(grad), None, None, None, None


def categorical_clipped_surrogate(
    logits: torch.Tensor,
    actions: torch.Tensor,
    old_logp: torch.Tensor,
    adv: torch.Tensor,
    clip: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """PPO's clipped surrogate loss and the entropy of a categorical policy, fused.

    Args:
        logits: ``(n, k)`` float32 (or float64) action logits; gradients flow into these only.
        actions: ``(n,)`` integer actions taken.
        old_logp: ``(n,)`` their log-probabilities under the policy that collected them.
        adv: ``(n,)`` advantages (already normalised, if they are to be).
        clip: the clipping coefficient ``c``.

    Returns:
        ``(policy loss, mean entropy, approximate KL (k3), clip fraction)``, 0-d tensors; the
        last two carry no gradient.
    """
    return _ClippedSurrogate.apply(logits, actions, old_logp, adv, clip)


def clipped_surrogate(
    logp: torch.Tensor,
    entropy: torch.Tensor,
    old_logp: torch.Tensor,
    adv: torch.Tensor,
    clip: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The same loss written with torch operations, from per-row log-probabilities and
    entropies (the Gaussian policy's, and the reference the fused version is tested against).

    Returns ``(policy loss, mean entropy, approximate KL (k3), clip fraction)``.
    """
    logratio = logp - old_logp
    ratio = logratio.exp()
    with torch.no_grad():
        approx_kl = ((ratio - 1) - logratio).mean()  # Schulman's k3
        clip_frac = ((ratio - 1).abs() > clip).float().mean()
    pg_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - clip, 1 + clip)).mean()
    return pg_loss, entropy.mean(), approx_kl, clip_frac
