"""PPO-family math against independent truth: GAE, credit assignment (design section 3), the
advantage mix (eq. 17), the Gaussian NLL (eq. 19), the actor-critic and the configuration."""

from __future__ import annotations

import math

import pytest
import torch

from deconav.agents.advantages import (
    gae,
    gaussian_nll,
    mix_advantages,
    redistribute,
    redistribute_fragment,
    segment_bounds,
)
from deconav.agents.config import PPOConfig, parse_overrides, train_config
from deconav.agents.networks import ActorCritic
from deconav.agents.settings import TrainingEnv
from deconav.errors import ConfigError

F64 = torch.float64


# -- GAE -------------------------------------------------------------------------------------


def gae_reference(r, v, next_v, term, done, gamma, lam):
    """Plain loops over columns and steps, in Python floats (double precision)."""
    adv = [[0.0] * len(r[0]) for _ in r]
    for i in range(len(r[0])):
        following = 0.0  # A_T = 0: nothing beyond the rollout
        for t in reversed(range(len(r))):
            delta = r[t][i] + gamma * (1 - term[t][i]) * next_v[t][i] - v[t][i]
            following = delta + gamma * lam * (1 - done[t][i]) * following
            adv[t][i] = following
    return adv


def random_rollout(seed, t_len=17, n=5):
    """float32, as the trainer's buffers."""
    g = torch.Generator().manual_seed(seed)
    values = torch.randn(t_len, n, generator=g)
    rewards = torch.randn(t_len, n, generator=g)
    u = torch.rand(t_len, n, generator=g)
    terminated, truncated = u < 0.15, (u >= 0.15) & (u < 0.3)
    dones = terminated | truncated
    # V(s_{t+1}) within an episode; V(final obs), a fresh number, where an episode ends or the
    # rollout stops (the final obs is not the next row's reset obs).
    final_values = torch.randn(t_len, n, generator=g)
    next_values = torch.cat([values[1:], final_values[-1:]])
    next_values = torch.where(dones, final_values, next_values)
    return rewards, values, next_values, terminated, truncated, dones


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize(("gamma", "lam"), [(0.99, 0.95), (0.9, 0.5), (1.0, 1.0)])
def test_gae_matches_loop_reference(seed, gamma, lam):
    rewards, values, next_values, terminated, truncated, dones = random_rollout(seed)
    assert terminated.any() and truncated.any()
    adv, ret = gae(rewards, values, next_values, terminated, dones, gamma, lam)
    as_lists = [x.int().tolist() for x in (terminated, dones)]
    expected = gae_reference(
        rewards.tolist(), values.tolist(), next_values.tolist(), *as_lists, gamma, lam
    )
    torch.testing.assert_close(adv, torch.tensor(expected), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(ret, adv + values)


def test_gae_truncation_bootstraps_and_termination_does_not():
    rewards, values, next_values, terminated, truncated, dones = random_rollout(5)
    gamma, lam = 0.9, 0.8
    adv, _ = gae(rewards, values, next_values, terminated, dones, gamma, lam)
    # At a done step the recursion stops: A_t = r_t + g V(final obs) - V_t, or r_t - V_t.
    expect_trunc = rewards + gamma * next_values - values
    expect_term = rewards - values
    torch.testing.assert_close(adv[truncated], expect_trunc[truncated])
    torch.testing.assert_close(adv[terminated], expect_term[terminated])
    # Changing V(final obs) moves a truncated step's advantage by gamma * change, a terminated
    # step's not at all.
    shifted, _ = gae(rewards, values, next_values + 1.0, terminated, dones, gamma, lam)
    torch.testing.assert_close((shifted - adv)[truncated], torch.full_like(adv[truncated], gamma))
    torch.testing.assert_close((shifted - adv)[terminated], torch.zeros_like(adv[terminated]))


def test_gae_lambda_one_is_monte_carlo_on_terminated_episode():
    gamma = 0.9
    rewards = torch.tensor([-0.15, 0.3, -0.15, 1.0, 60.0])
    values = torch.tensor([2.0, -1.0, 0.5, 3.0, 7.0])
    next_values = torch.cat([values[1:], torch.tensor([123.0])])  # last is ignored
    terminated = torch.tensor([0, 0, 0, 0, 1], dtype=torch.bool)
    returns = [sum(gamma**k * float(r) for k, r in enumerate(rewards[t:])) for t in range(5)]
    col = [x.unsqueeze(1) for x in (rewards, values, next_values, terminated, terminated)]
    adv, ret = gae(*col, gamma=gamma, lam=1.0)
    torch.testing.assert_close(ret[:, 0], torch.tensor(returns))
    torch.testing.assert_close(adv[:, 0], torch.tensor(returns) - values)


def test_gae_hand_computed_three_steps():
    # gamma 0.9, lambda 0.8 (g*l = 0.72), episode terminates at step 2.
    # delta_0 = 1 + 0.9 * 1.0 - 0.5 = 1.4; delta_1 = 2 + 0.9 * 1.5 - 1.0 = 2.35; delta_2 = 3 - 1.5 = 1.5
    # A_2 = 1.5; A_1 = 2.35 + 0.72 * 1.5 = 3.43; A_0 = 1.4 + 0.72 * 3.43 = 3.8696
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.tensor([[0.5], [1.0], [1.5]])
    next_values = torch.tensor([[1.0], [1.5], [99.0]])
    done = torch.tensor([[False], [False], [True]])
    adv, ret = gae(rewards, values, next_values, done, done, 0.9, 0.8)
    torch.testing.assert_close(adv[:, 0], torch.tensor([3.8696, 3.43, 1.5]))
    torch.testing.assert_close(ret[:, 0], torch.tensor([4.3696, 4.43, 3.0]))


# -- credit assignment -------------------------------------------------------------------------


def fragments(dones_col):
    """(start, end_inclusive) of each fragment of one column; the rollout end closes the last."""
    out, start = [], 0
    for t, d in enumerate(dones_col.tolist()):
        if d or t == len(dones_col) - 1:
            out.append((start, t))
            start = t + 1
    return out


def random_ca_rollout(seed, t_len=40, n=6):
    kw = {"generator": torch.Generator().manual_seed(seed), "dtype": F64}
    u = torch.rand(t_len, n, **kw)
    terminated, dones = u < 0.12, u < 0.2  # 60 % of the ends are terminal
    outcome = torch.where(torch.rand(t_len, n, **kw) < 0.5, 60.0, -30.0) * terminated
    rewards = -0.15 + 0.1 * torch.randn(t_len, n, **kw) + outcome
    outcome[~terminated] = 7.0  # junk where not terminal: must be ignored
    return rewards, outcome, terminated, dones


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("segments", [1, 2, 3, 4, 7])
@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99, 1.0])
def test_redistribution_conserves_each_fragment_return(seed, segments, gamma):
    rewards, outcome, terminated, dones = random_ca_rollout(seed)
    out = redistribute(rewards, outcome, terminated, dones, segments, gamma)
    n_terminal = 0
    for i in range(rewards.shape[1]):
        for start, end in fragments(dones[:, i]):
            before, after = rewards[start : end + 1, i], out[start : end + 1, i]
            assert float(after.sum()) == pytest.approx(float(before.sum()), abs=1e-9)
            if not terminated[end, i]:  # cut by truncation or by the rollout end: untouched
                assert torch.equal(after, before)
            else:
                n_terminal += 1
    assert n_terminal > 5
    if segments == 1:
        assert torch.equal(out, rewards)


def test_segment_bounds_examples():
    assert segment_bounds(10, 4) == [(0, 3), (3, 6), (6, 9), (9, 10)]  # P = round(2.5) = 3
    assert segment_bounds(6, 4) == [(0, 2), (2, 4), (4, 6)]  # P = 2, the 4th would be empty
    assert segment_bounds(2, 4) == [(0, 1), (1, 2)]  # P = round(0.5) = 1
    assert segment_bounds(1, 4) == [(0, 1)]  # P = max(1, round(0.25)) = 1
    assert segment_bounds(8, 4) == [(0, 2), (2, 4), (4, 6), (6, 8)]
    assert segment_bounds(13, 4) == [(0, 3), (3, 6), (6, 9), (9, 13)]  # last takes the rest
    assert segment_bounds(7, 1) == [(0, 7)]


@pytest.mark.parametrize("length", range(1, 41))
@pytest.mark.parametrize("segments", range(1, 9))
def test_segment_bounds_tile_the_fragment(length, segments):
    p = max(1, math.floor(length / segments + 0.5))
    bounds = segment_bounds(length, segments)
    assert bounds[0][0] == 0 and bounds[-1][1] == length
    pairs = zip(bounds, bounds[1:], strict=False)
    assert all(a[1] == b[0] for a, b in pairs)  # contiguous, no gaps
    assert all(start < end for start, end in bounds)
    assert len(bounds) == min(segments, math.ceil(length / p))
    assert all(end - start == p for start, end in bounds[:-1])


@pytest.mark.parametrize("gamma", [0.3, 0.99, 1.0])
def test_one_segment_is_identity(gamma):
    rewards = torch.tensor([-0.15, 0.2, -0.15, 59.85], dtype=F64)
    assert torch.equal(redistribute_fragment(rewards, 60.0, 1, gamma), rewards)


def test_hand_worked_fragment_t8_n4():
    # T = 8, N = 4: P = 2, segments [0,2) [2,4) [4,6) [6,8); gamma = 0.5.
    # w ~ [0.5^6, 0.5^4, 0.5^2, 1] = [1, 4, 16, 64] / 64, normalised: [1, 4, 16, 64] / 85.
    # Shares of 60: 60/85, 240/85, 960/85 spread over 2 steps each: 30/85, 120/85, 480/85.
    # The last segment's share 3840/85 stays on the terminal step: 60 - 60 * 21/85 = 3840/85.
    rewards = torch.tensor([-0.15] * 7 + [60.0], dtype=F64)
    expected = torch.tensor(
        [-0.15 + 30 / 85] * 2
        + [-0.15 + 120 / 85] * 2
        + [-0.15 + 480 / 85] * 2
        + [-0.15, 3840 / 85],
        dtype=F64,
    )
    torch.testing.assert_close(redistribute_fragment(rewards, 60.0, 4, 0.5), expected)
    # The same fragment inside a rollout, after a truncated fragment of 2 steps and followed by
    # an unfinished one: only its own steps change, by the same amounts.
    col = torch.cat([torch.tensor([1.0, 2.0], dtype=F64), rewards, torch.tensor([3.0], dtype=F64)])
    outcome = torch.zeros(11, 1, dtype=F64)
    terminated, dones = torch.zeros(2, 11, 1, dtype=torch.bool)
    outcome[9], terminated[9], dones[1], dones[9] = 60.0, True, True, True
    out = redistribute(col.unsqueeze(1), outcome, terminated, dones, 4, 0.5)[:, 0]
    torch.testing.assert_close(out, torch.cat([col[:2], expected, col[-1:]]))


def test_hand_worked_long_last_segment_keeps_share_on_terminal_step():
    # T = 7, N = 2: P = round(3.5) = 4, segments [0,4) [4,7); gamma = 0.5, outcome -30.
    # w ~ [0.5^4, 1] = [1, 16] / 16 -> [1/17, 16/17]. First segment: -30/17 over 4 steps.
    # Steps 4, 5 keep -0.15; the terminal step: -30.15 - (-30) * (1/17) = -30.15 + 30/17.
    rewards = torch.tensor([-0.15] * 6 + [-30.15], dtype=F64)
    expected = torch.tensor([-0.15 - 7.5 / 17] * 4 + [-0.15, -0.15, -30.15 + 30 / 17], dtype=F64)
    torch.testing.assert_close(redistribute_fragment(rewards, -30.0, 2, 0.5), expected)


def test_redistribution_stays_in_terminal_fragment_and_column():
    t_len, n = 12, 3
    rewards = torch.arange(t_len * n, dtype=F64).reshape(t_len, n) * 0.01 - 0.15
    outcome = torch.zeros(t_len, n, dtype=F64)
    terminated, dones = torch.zeros(2, t_len, n, dtype=torch.bool)
    dones[2, 1] = True  # truncation in column 1, then a fragment 3..9 ending at the goal
    dones[9, 1] = terminated[9, 1] = True
    outcome[9, 1] = 60.0
    rewards[9, 1] += 60.0
    dones[5, 0] = dones[5, 2] = True  # truncations elsewhere
    outcome[2, 1] = outcome[5, 0] = outcome[-1, 2] = 9.0  # not terminal: ignored
    out = redistribute(rewards, outcome, terminated, dones, 4, 0.9)
    changed = out != rewards
    inside = torch.zeros_like(changed)
    inside[3:10, 1] = True
    # 7 steps, N = 4: P = 2, segments [3,5) [5,7) [7,9) [9,10): every step gets a share.
    assert torch.equal(changed, inside)
    assert float(out[3:10, 1].sum()) == pytest.approx(float(rewards[3:10, 1].sum()))


# -- eq. 17 and eq. 19 -------------------------------------------------------------------------


def test_mix_advantages_eq17():
    a = torch.tensor([1.0, -2.0, 0.5])
    b = torch.tensor([4.0, 0.0, -1.0])
    torch.testing.assert_close(mix_advantages(a, b, 0.5, 0.5), torch.tensor([2.5, -1.0, -0.25]))
    torch.testing.assert_close(mix_advantages(a, b, 0.3, 2.0), torch.tensor([8.3, -0.6, -1.85]))
    assert torch.equal(mix_advantages(a, b, 1.0, 0.0), a)


def test_gaussian_nll_eq19_and_torch():
    g = torch.Generator().manual_seed(0)
    mean, target = torch.randn(64, generator=g, dtype=F64), torch.randn(64, generator=g, dtype=F64)
    logvar = torch.rand(64, generator=g, dtype=F64) * 6 - 3
    by_hand = sum(
        (h - r) ** 2 / (2 * math.exp(lv)) + 0.5 * lv
        for h, r, lv in zip(mean.tolist(), target.tolist(), logvar.tolist(), strict=True)
    ) / len(mean)
    loss = gaussian_nll(mean, logvar, target)
    assert float(loss) == pytest.approx(by_hand, abs=1e-9)
    ref = torch.nn.GaussianNLLLoss(full=False, reduction="mean")(mean, target, logvar.exp())
    assert float(loss) == pytest.approx(float(ref), abs=1e-6)


# -- ActorCritic -------------------------------------------------------------------------------

OBS, A = 10, 15


def net(action_type: str = "discrete", **kw):
    torch.manual_seed(0)
    cfg = PPOConfig(hidden_sizes=[32, 16], env=TrainingEnv(action_type=action_type), **kw)
    return ActorCritic(OBS, 2 if action_type == "continuous" else A, cfg)


def test_discrete_shapes_and_categorical():
    model, obs = net(credit_assignment=True), torch.randn(7, OBS)
    head, h, aux = model.policy(obs)
    assert head.shape == (7, A) and h.shape == (7, 16) and aux is None
    v, v_ca = model.values(obs)
    assert v.shape == (7,) and v_ca.shape == (7,)
    assert net().values(obs)[1] is None
    actions = torch.randint(0, A, (7,))
    logp, ent = model.log_prob_entropy(head, actions)
    dist = torch.distributions.Categorical(logits=head)
    torch.testing.assert_close(logp, dist.log_prob(actions))
    torch.testing.assert_close(ent, dist.entropy())
    assert torch.equal(model.greedy(head), head.argmax(-1))


def test_aux_to_policy_widens_action_head_and_gathers():
    model, obs = net(aux=True, aux_to_policy=True), torch.randn(6, OBS)
    assert model.action_head.in_features == 16 + 2 * A
    assert net(aux=True, aux_to_policy=False).action_head.in_features == 16
    head, h, (mean, logvar) = model.policy(obs)
    assert mean.shape == logvar.shape == (6, A)
    x = torch.cat([h, mean, (0.5 * logvar).exp()], dim=-1)  # predicted mean and std
    torch.testing.assert_close(head, model.action_head(x))
    actions = torch.tensor([0, 3, 14, 7, 7, 1])
    m, lv = model.aux_for_actions(h, (mean, logvar), actions)
    rows = torch.arange(6)
    assert torch.equal(m, mean[rows, actions]) and torch.equal(lv, logvar[rows, actions])
    with torch.no_grad():
        model.aux_head.bias[A:] = 100.0
    assert torch.all(model.policy(obs)[2][1] == PPOConfig().aux_logvar_max)


def test_continuous_normal_and_greedy_clip():
    model = net(action_type="continuous")
    with torch.no_grad():
        model.log_std.copy_(torch.tensor([-0.3, 0.4]))
    head, _, _ = model.policy(torch.randn(9, OBS))
    assert head.shape == (9, 2)
    actions = torch.randn(9, 2)
    logp, ent = model.log_prob_entropy(head, actions)
    dist = torch.distributions.Normal(head, model.log_std.exp())
    torch.testing.assert_close(logp, dist.log_prob(actions).sum(-1))
    torch.testing.assert_close(ent, dist.entropy().sum(-1))
    wide = torch.tensor([[2.0, -3.0], [0.5, -0.2], [-1.5, 1.0]])
    assert torch.equal(model.greedy(wide), torch.tensor([[1.0, -1.0], [0.5, -0.2], [-1.0, 1.0]]))


@pytest.mark.parametrize("action_type", ["discrete", "continuous"])
def test_seeded_sampling_is_reproducible(action_type):
    model = net(action_type=action_type)
    with torch.no_grad():
        head = model.policy(torch.randn(64, OBS))[0]
    draws = [model.sample(head, torch.Generator().manual_seed(s)) for s in (7, 7, 8)]
    assert torch.equal(draws[0][0], draws[1][0]) and torch.equal(draws[0][1], draws[1][1])
    assert not torch.equal(draws[0][0], draws[2][0])
    torch.testing.assert_close(draws[0][1], model.log_prob_entropy(head, draws[0][0])[0])


# -- configuration -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("algo", "reward", "ca", "aux"),
    [
        ("ppo", "base", False, False),
        ("ppo-s", "default", False, False),
        ("ppo-sc", "default", True, False),
        ("ppo-sa", "default", False, True),
        ("ppo-sca", "default", True, True),
    ],
)
def test_variant_switches(algo, reward, ca, aux):
    cfg = train_config(algo)
    assert (cfg.algo, cfg.env.reward, cfg.credit_assignment, cfg.aux) == (algo, reward, ca, aux)


BAD = [("learning_rate", 1e-3), ("lr", "fast"), ("update_epochs", 2.5), ("anneal_lr", "yes")]


@pytest.mark.parametrize(("field", "value"), BAD)
def test_bad_overrides_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field) as err:
        train_config("ppo-s", overrides={field: value})
    assert err.value.field == field


def test_unknown_algo():
    with pytest.raises(ConfigError, match="algo") as err:
        train_config("ppo-x")
    assert err.value.field == "algo"


def test_parse_overrides():
    values = parse_overrides(["lr=1e-3", "hidden_sizes=[64, 64]"])
    cfg = train_config("ppo-s", overrides=values)
    assert cfg.lr == 0.001 and isinstance(cfg.lr, float) and cfg.hidden_sizes == [64, 64]
    with pytest.raises(ConfigError, match="lr"):
        parse_overrides(["lr"])


def test_yaml_unknown_key_names_file_and_key(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("lr: 0.001\nbatchsize: 64\n")
    with pytest.raises(ConfigError, match="batchsize") as err:
        train_config("ppo-s", file=path)
    assert str(path) in str(err.value)


def test_aux_to_policy_refused_for_continuous():
    with pytest.raises(ConfigError, match="aux_to_policy"):
        train_config("ppo-sa", overrides={"action_type": "continuous"})
    cfg = train_config("ppo-sa", overrides={"action_type": "continuous", "aux_to_policy": False})
    assert cfg.aux and not cfg.aux_to_policy


def test_target_kl_can_be_disabled(tmp_path):
    # The field is documented "None = never" and the trainer checks `is not None`.
    assert train_config("ppo-s", overrides={"target_kl": None}).target_kl is None
    path = tmp_path / "nokl.yaml"
    path.write_text("target_kl: null\n")
    assert train_config("ppo-s", file=path).target_kl is None


def test_activation_names_are_listed_once_and_every_one_builds():
    from deconav.agents import networks
    from deconav.agents.settings import ACTIVATIONS

    for name in ACTIVATIONS:
        for exact in (False, True):
            layer = networks.activation(name, exact)()
            x = torch.linspace(-3, 3, 13)
            reference = {"tanh": torch.tanh, "relu": torch.relu, "elu": torch.nn.functional.elu}
            assert torch.allclose(layer(x), reference[name](x), atol=1e-6), (name, exact)
    with pytest.raises(ConfigError, match="activation"):
        train_config("ppo-s", overrides={"activation": "gelu"})
    assert set(networks._ACTIVATIONS) == set(ACTIVATIONS)
