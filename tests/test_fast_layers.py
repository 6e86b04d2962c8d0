"""The compiled tanh and the padded head against torch's own layers (independent truth)."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from deconav.agents.activations import FastTanh, fast_tanh
from deconav.agents.config import PPOConfig
from deconav.agents.networks import ActorCritic, HeadLinear, categorical_sample


def test_fast_tanh_matches_float64_tanh_everywhere():
    x = torch.linspace(-30.0, 30.0, 1_200_001)
    y = fast_tanh(x)
    assert y.dtype == torch.float32
    err = (y.double() - torch.tanh(x.double())).abs().max().item()
    assert err < 5e-7  # torch's own float32 tanh is within 6e-8; the interpolant, 3e-7
    assert y.abs().max().item() <= 1.0  # so 1 - y**2 is never negative


def test_fast_tanh_special_values():
    x = torch.tensor([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e-30, -1e-30, 9.0, -9.5])
    y = fast_tanh(x)
    assert math.isnan(y[0])
    assert y[1:].tolist() == pytest.approx(torch.tanh(x[1:]).tolist(), abs=1e-7)
    assert math.copysign(1.0, y[4].item()) == -1.0  # tanh(-0) = -0
    assert y[5].item() == pytest.approx(1e-30, rel=1e-6)  # tiny inputs keep their value


def test_fast_tanh_gradient_is_one_minus_square():
    x = (torch.randn(257, 33) * 2).requires_grad_()
    g = torch.randn(257, 33)
    (fast_tanh(x) * g).sum().backward()
    t = torch.tanh(x.detach().double())
    assert torch.allclose(x.grad.double(), g.double() * (1 - t**2), atol=2e-6)


def test_fast_tanh_non_contiguous_and_other_dtypes():
    x = torch.randn(64, 40)[:, ::3]  # a strided view
    assert torch.allclose(fast_tanh(x), torch.tanh(x), atol=5e-7)
    xd = torch.randn(10, dtype=torch.float64)
    assert torch.equal(fast_tanh(xd), torch.tanh(xd))  # float64 takes torch's exact tanh
    assert torch.equal(fast_tanh(torch.empty(0, 5)), torch.empty(0, 5))


def test_fast_tanh_exports_as_torch_tanh():
    """An exported network (for a robot) holds aten's tanh, not a call into numba."""
    graph = str(torch.export.export(FastTanh(), (torch.randn(3, 4),)).graph)
    assert "aten.tanh" in graph


@pytest.mark.parametrize("n_out", [15, 30, 2, 16, 1])
def test_head_linear_equals_nn_linear(n_out):
    torch.manual_seed(0)
    head = HeadLinear(128, n_out)
    ref = nn.Linear(128, n_out)
    ref.load_state_dict(head.state_dict())  # same parameter names and shapes
    x = torch.randn(300, 128)
    y, y_ref = head(x), ref(x)
    assert y.shape == (300, n_out)
    assert torch.allclose(y, y_ref, atol=1e-5)
    g = torch.randn_like(y)
    (y * g).sum().backward()
    (y_ref * g).sum().backward()
    assert torch.allclose(head.weight.grad, ref.weight.grad, atol=1e-4)
    assert torch.allclose(head.bias.grad, ref.bias.grad, atol=1e-4)


def test_actor_critic_matches_a_torch_tanh_twin():
    """The whole network with the compiled tanh and padded heads equals plain torch layers."""
    cfg = PPOConfig(aux=True, aux_to_policy=True)
    fast = ActorCritic(30, 15, cfg)
    twin = ActorCritic(30, 15, cfg)
    twin.load_state_dict(fast.state_dict())
    for module in list(twin.modules()):
        for child_name, child in list(module.named_children()):
            if isinstance(child, FastTanh):
                setattr(module, child_name, nn.Tanh())
    obs = torch.randn(500, 30)
    head, _, (mean, logvar) = fast.policy(obs)
    head_t, _, (mean_t, logvar_t) = twin.policy(obs)
    assert torch.allclose(head, head_t, atol=1e-5)
    assert torch.allclose(mean, mean_t, atol=1e-5) and torch.allclose(logvar, logvar_t, atol=1e-5)
    assert torch.allclose(fast.values(obs)[0], twin.values(obs)[0], atol=1e-5)


_MALLOC_PROBE = """
import ctypes, json
from deconav.agents.cpu import keep_freed_memory

libc = ctypes.CDLL(None)
names = ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
         "fordblks", "keepcost")
MallInfo2 = type("MallInfo2", (ctypes.Structure,), {"_fields_": [(n, ctypes.c_size_t) for n in names]})
libc.mallinfo2.restype = MallInfo2
libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]

def mapped(size):  # whether glibc serves a block of this size by mmap (not from the heap)
    before = libc.mallinfo2().hblks
    block = libc.malloc(size)
    fresh = libc.mallinfo2().hblks - before
    libc.free(block)
    return fresh == 1

# Freeing the 8 MiB block raises glibc's adaptive threshold to 8 MiB, not to 16.
out = {"control": mapped(8 << 20), "first": keep_freed_memory(), "after_first": mapped(16 << 20),
       "second": keep_freed_memory(), "after_second": mapped(16 << 20)}
print(json.dumps(out))
"""


def test_keep_freed_memory_takes_and_is_idempotent():
    """In a fresh process (the setting is per process and cached): a 16 MiB block is mapped from
    the kernel before the setting and served from the heap after it, and a second call keeps it.
    glibc's ``mallinfo2`` counts the mapped blocks."""
    import ctypes
    import json
    import subprocess
    import sys

    if not hasattr(ctypes.CDLL(None), "mallinfo2"):
        pytest.skip("not glibc 2.33+: the setting is documented to do nothing")
    out = subprocess.run(
        [sys.executable, "-c", _MALLOC_PROBE], capture_output=True, text=True, check=True
    ).stdout
    probe = json.loads(out.splitlines()[-1])
    assert probe["control"], "the probe cannot see a mapped block: the check would be void"
    assert probe["first"] is True and probe["second"] is True
    assert not probe["after_first"] and not probe["after_second"]


def test_categorical_sample_frequencies_match_probabilities():
    probs = torch.tensor([0.5, 0.0, 0.2, 0.25, 0.05, 0.0])
    n = 200_000
    gen = torch.Generator().manual_seed(3)
    actions = categorical_sample(probs.expand(n, -1), gen)
    counts = torch.bincount(actions, minlength=6).double()
    assert counts[1] == 0 and counts[5] == 0  # probability zero is never drawn, even last
    sigma = (n * probs * (1 - probs)).sqrt()
    assert ((counts - n * probs).abs() <= 5 * sigma + 1e-9).all()


def test_categorical_sample_is_seeded_and_row_wise():
    probs = torch.softmax(torch.randn(64, 15), -1)
    a = categorical_sample(probs, torch.Generator().manual_seed(7))
    b = categorical_sample(probs, torch.Generator().manual_seed(7))
    assert torch.equal(a, b) and a.shape == (64,) and a.dtype == torch.int64
    one_hot = torch.nn.functional.one_hot(torch.arange(15), 15).float()
    assert torch.equal(categorical_sample(one_hot), torch.arange(15))  # certain rows
