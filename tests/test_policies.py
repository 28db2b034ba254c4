"""DuelingDQNPolicy (README, PCDQN): eq. 5 aggregation, plain head, default trunk, stream layers."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from torch import nn

from sb3_pcdqn import PCDQN, DuelingDQNPolicy
from sb3_pcdqn.dqn.policies import DuelingHead

OBS2 = spaces.Box(-10.0, 10.0, shape=(2,), dtype=np.float32)
ACT3 = spaces.Discrete(3)


def _lr(_: float) -> float:
    return 1e-3


def _linears(module: nn.Module) -> list[nn.Linear]:
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


def _head_linears(head: DuelingHead) -> list[nn.Linear]:
    """The Linear layers of a head outside its shared trunk."""
    trunk = {id(m) for m in _linears(head.trunk)}
    return [m for m in _linears(head) if id(m) not in trunk]


@th.no_grad()
def _set_value_advantage(head: DuelingHead, w_v: list, b_v: list, w_a: list, b_a: list) -> None:
    """Set the output layers of the value and advantage streams, whichever way the head stores them."""
    w_v, b_v, w_a, b_a = (th.tensor(x, dtype=th.float32) for x in (w_v, b_v, w_a, b_a))
    fused = getattr(head, "value_advantage", None)
    if fused is not None:  # one Linear(trunk, 1 + n_actions): row 0 is V, rows 1.. are A
        fused.weight.copy_(th.cat([w_v, w_a]))
        fused.bias.copy_(th.cat([b_v, b_a]))
        return
    value, advantage = _linears(head.value)[-1], _linears(head.advantage)[-1]
    value.weight.copy_(w_v)
    value.bias.copy_(b_v)
    advantage.weight.copy_(w_a)
    advantage.bias.copy_(b_a)


# V(x) = x0 + 2 x1 + 0.5; A(x) = (x0, x1, x0 + x1 - 3)
W_V, B_V = [[1.0, 2.0]], [0.5]
W_A, B_A = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], [0.0, 0.0, -3.0]
X = [[1.0, 2.0], [3.0, 3.0], [-2.0, 0.0], [4.0, -1.0]]
# by hand, row by row:
#   [1, 2]:  V = 5.5,  A = (1, 2, 0),   mean A = 1    -> Q = (5.5, 6.5, 4.5)
#   [3, 3]:  V = 9.5,  A = (3, 3, 3),   mean A = 3    -> Q = (9.5, 9.5, 9.5)
#   [-2, 0]: V = -1.5, A = (-2, 0, -5), mean A = -7/3 -> Q = (-7/6, 5/6, -25/6)
#   [4, -1]: V = 2.5,  A = (4, -1, 0),  mean A = 1    -> Q = (5.5, 0.5, 1.5)
Q_EQ5 = [[5.5, 6.5, 4.5], [9.5, 9.5, 9.5], [-7 / 6, 5 / 6, -25 / 6], [5.5, 0.5, 1.5]]
# the same with the max instead of the mean (V + A - max A) and with the mean over the whole batch
Q_MAX = [[4.5, 5.5, 3.5], [9.5, 9.5, 9.5], [-3.5, -1.5, -6.5], [2.5, -2.5, -1.5]]
BATCH_MEAN_A = (1 + 2 + 0 + 3 + 3 + 3 - 2 + 0 - 5 + 4 - 1 + 0) / 12  # 8 / 12


def test_dueling_head_aggregates_by_eq5_per_row() -> None:
    head = DuelingHead(2, 3, net_arch=[], dueling_net_arch=[], activation_fn=nn.ReLU, dueling=True)
    assert len(_linears(head.trunk)) == 0  # empty trunk: the streams see the features as they are
    _set_value_advantage(head, W_V, B_V, W_A, B_A)
    q = head(th.tensor(X)).detach().numpy()
    assert q.shape == (4, 3)
    np.testing.assert_allclose(q, Q_EQ5, rtol=1e-6, atol=1e-6)
    # not the max-aggregation of eq. 4, not a mean over the batch
    assert not np.allclose(q, Q_MAX, atol=1e-3)
    v = np.array([5.5, 9.5, -1.5, 2.5])[:, None]
    a = np.array([[1, 2, 0], [3, 3, 3], [-2, 0, -5], [4, -1, 0]], dtype=float)
    assert not np.allclose(q, v + a - BATCH_MEAN_A, atol=1e-3)


def test_dueling_policy_q_net_aggregates_by_eq5() -> None:
    policy = DuelingDQNPolicy(OBS2, ACT3, _lr, net_arch=[])
    head = policy.q_net.q_net
    assert isinstance(head, DuelingHead) and head.dueling
    _set_value_advantage(head, W_V, B_V, W_A, B_A)
    with th.no_grad():
        q = policy.q_net(th.tensor(X)).numpy()
    np.testing.assert_allclose(q, Q_EQ5, rtol=1e-6, atol=1e-6)
    # greedy actions follow the aggregated Q (ties broken by the first index)
    actions, _ = policy.predict(np.array(X, dtype=np.float32), deterministic=True)
    assert actions.tolist() == [1, 0, 1, 0]


def test_dueling_aggregation_is_invariant_to_advantage_offset() -> None:
    """Adding a constant to every advantage leaves Q unchanged (the mean removes it), V shifts Q."""
    head = DuelingHead(2, 3, net_arch=[], dueling_net_arch=[], activation_fn=nn.ReLU, dueling=True)
    _set_value_advantage(head, W_V, B_V, W_A, [7.0, 7.0, 4.0])  # every advantage + 7
    q = head(th.tensor(X)).detach().numpy()
    np.testing.assert_allclose(q, Q_EQ5, rtol=1e-6, atol=1e-6)
    _set_value_advantage(head, W_V, [1.5], W_A, B_A)  # V + 1
    q = head(th.tensor(X)).detach().numpy()
    np.testing.assert_allclose(q, np.array(Q_EQ5) + 1.0, rtol=1e-6, atol=1e-6)


def test_plain_head_is_one_linear_layer() -> None:
    head = DuelingHead(2, 3, net_arch=[], dueling_net_arch=[], activation_fn=nn.ReLU, dueling=False)
    lins = _linears(head)
    assert len(lins) == 1 and tuple(lins[0].weight.shape) == (3, 2)
    with th.no_grad():
        lins[0].weight.copy_(th.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]))
        lins[0].bias.copy_(th.tensor([0.0, 0.0, -3.0]))
    q = head(th.tensor(X)).detach().numpy()
    np.testing.assert_allclose(q, [[1, 2, 0], [3, 3, 3], [-2, 0, -5], [4, -1, 0]], atol=1e-6)


def test_policy_dueling_false_gives_plain_head_on_default_trunk() -> None:
    policy = DuelingDQNPolicy(OBS2, ACT3, _lr, dueling=False)
    for net in (policy.q_net, policy.q_net_target):
        head = net.q_net
        assert not head.dueling
        trunk = _linears(head.trunk)
        assert [tuple(m.weight.shape) for m in trunk] == [(256, 2)]
        assert [tuple(m.weight.shape) for m in _head_linears(head)] == [(3, 256)]


def test_default_trunk_is_one_256_relu_layer() -> None:
    policy = DuelingDQNPolicy(OBS2, ACT3, _lr)
    head = policy.q_net.q_net
    assert head.dueling
    layers = list(head.trunk)
    assert len(layers) == 2
    assert isinstance(layers[0], nn.Linear) and (layers[0].in_features, layers[0].out_features) == (2, 256)
    assert isinstance(layers[1], nn.ReLU)
    # the two streams end in V (1 output) and A (n_actions outputs) on the 256 trunk, no hidden layers
    outs = _head_linears(head)
    assert all(m.in_features == 256 for m in outs)
    assert sum(m.out_features for m in outs) == 1 + 3
    # target network has the same structure and starts as a copy
    for p, p_t in zip(policy.q_net.parameters(), policy.q_net_target.parameters()):
        assert p.shape == p_t.shape and th.equal(p, p_t)


def test_pcdqn_mlp_policy_is_the_dueling_policy() -> None:
    assert PCDQN.policy_aliases["MlpPolicy"] is DuelingDQNPolicy


def test_dueling_net_arch_adds_hidden_layers_to_each_stream() -> None:
    policy = DuelingDQNPolicy(OBS2, ACT3, _lr, net_arch=[64], dueling_net_arch=[32, 16])
    head = policy.q_net.q_net
    assert [tuple(m.weight.shape) for m in _linears(head.trunk)] == [(64, 2)]
    shapes = sorted(tuple(m.weight.shape) for m in _head_linears(head))
    # value: 64 -> 32 -> 16 -> 1, advantage: 64 -> 32 -> 16 -> 3
    assert shapes == sorted([(32, 64), (16, 32), (1, 16), (32, 64), (16, 32), (3, 16)])
    # the hidden stream layers are followed by the activation
    n_relu = sum(isinstance(m, nn.ReLU) for m in head.modules())
    assert n_relu == 1 + 2 * 2
    # and the output is still eq. 5: the per-row mean over actions of Q equals V
    x = th.randn(5, 2)
    with th.no_grad():
        q = policy.q_net(x)
        hidden = head.trunk(x)
        if hasattr(head, "streams"):
            v, a = head.streams(x)
        else:
            v, a = head.value(hidden), head.advantage(hidden)
    np.testing.assert_allclose(q.numpy(), (v + a - a.mean(dim=1, keepdim=True)).numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(q.mean(dim=1).numpy(), v[:, 0].numpy(), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("dueling_net_arch", [[], [8]])
def test_dueling_flags_survive_constructor_parameters(dueling_net_arch: list[int]) -> None:
    policy = DuelingDQNPolicy(OBS2, ACT3, _lr, net_arch=[16], dueling_net_arch=dueling_net_arch, dueling=True)
    params = policy._get_constructor_parameters()
    assert params["dueling"] is True and params["dueling_net_arch"] == dueling_net_arch
    assert params["net_arch"] == [16]
    rebuilt = DuelingDQNPolicy(**{k: v for k, v in params.items() if k != "lr_schedule"}, lr_schedule=_lr)
    assert [p.shape for p in rebuilt.parameters()] == [p.shape for p in policy.parameters()]
