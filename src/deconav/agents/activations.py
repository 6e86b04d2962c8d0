"""A tanh for the actor and critic that is ten times cheaper than ``torch.tanh`` on this CPU.

PyTorch's float32 tanh on CPU (SLEEF, 1-ulp accurate) costs about 3.5 ns per element here: with
two 128-wide tanh layers in each of the two networks it took a quarter of a PPO minibatch update
(0.9 ms of a 2048 x 128 activation, against 0.9 ms for the 128 x 128 matrix product feeding it;
measured 2026-12-17 on AMD EPYC Zen 3, `docs/benchmarks.md`). :class:`FastTanh` evaluates Eigen's
13/6-degree rational interpolant (the one TensorFlow and XLA use on CPU) in a compiled loop that
LLVM vectorises: about 0.35 ns per element, within 3e-7 of the exact value, always in [-1, 1].
The backward pass is ``grad * (1 - y**2)`` from the saved output, as for ``torch.tanh``.

Inputs that are not float32 on the CPU, and code that is being traced or compiled (an export),
get ``torch.tanh``.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import torch
from torch import nn

_F = np.float32
# Eigen's generic_fast_tanh_float: odd numerator, even denominator, input clamped to [-9, 9]
# (beyond which tanh is +-1 in float32).
_A1, _A3, _A5, _A7 = _F(4.89352455891786e-03), _F(6.37261928875436e-04), _F(1.48572235717979e-05), _F(5.12229709037114e-08)  # fmt: skip
_A9, _A11, _A13 = _F(-8.60467152213735e-11), _F(2.00018790482477e-13), _F(-2.76076847742355e-16)
_B0, _B2, _B4, _B6 = _F(4.89352518554385e-03), _F(2.26843463243900e-03), _F(1.18534705686654e-04), _F(1.19825839466702e-06)  # fmt: skip

# No "nnan": a NaN input must stay NaN (a diverged network should look diverged). The kernels
# release the GIL: with update_threads = 2 the critic's run in a second thread beside the actor's.
_MATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


@nb.njit(cache=True, nogil=True, fastmath=_MATH, boundscheck=False, error_model="numpy")
def _tanh_kernel(x: np.ndarray, y: np.ndarray) -> None:
    for i in range(x.size):
        v = x[i]
        c = min(max(v, _F(-9.0)), _F(9.0))
        c2 = c * c
        p = _A13 * c2 + _A11
        p = p * c2 + _A9
        p = p * c2 + _A7
        p = p * c2 + _A5
        p = p * c2 + _A3
        p = p * c2 + _A1
        q = _B6 * c2 + _B4
        q = q * c2 + _B2
        q = q * c2 + _B0
        t = min(max(c * p / q, _F(-1.0)), _F(1.0))
        y[i] = t if v == v else v  # NaN in, NaN out


@nb.njit(cache=True, nogil=True, fastmath=_MATH, boundscheck=False)
def _tanh_grad_kernel(grad: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    for i in range(grad.size):
        out[i] = grad[i] * (_F(1.0) - y[i] * y[i])


def _flat(t: torch.Tensor) -> np.ndarray:
    return t.detach().numpy().reshape(-1)


class _FastTanhFunction(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        x = x.contiguous()
        y = torch.empty_like(x)
        _tanh_kernel(_flat(x), _flat(y))
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        grad = grad.contiguous()
        out = torch.empty_like(grad)
        _tanh_grad_kernel(_flat(grad), _flat(y), _flat(out))
        return out


def fast_tanh(x: torch.Tensor) -> torch.Tensor:
    """``tanh(x)``, by the compiled rational interpolant when ``x`` is a float32 CPU tensor."""
    if (
        x.dtype != torch.float32
        or x.device.type != "cpu"
        or torch.jit.is_tracing()
        or torch.compiler.is_compiling()
    ):
        return torch.tanh(x)
    if torch.is_grad_enabled() and x.requires_grad:
        return _FastTanhFunction.apply(x)
    # No graph to record: skip autograd's bookkeeping (20 us a call).
    y = torch.empty(x.shape, dtype=torch.float32)
    _tanh_kernel(_flat(x.contiguous()), _flat(y))
    return y


class FastTanh(nn.Module):
    """Drop-in for ``nn.Tanh`` (no parameters, so state dicts are unchanged)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return fast_tanh(x)
