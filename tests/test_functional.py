"""The closed-form gradient step (sb3_pcdqn.dqn.functional) against autograd, stacking, and its binding to PCDQN."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn

from sb3_pcdqn import PCDQN, make_minefield_vec_env
from sb3_pcdqn.dqn.flat import FlatPolicies, layout_of
from sb3_pcdqn.dqn.functional import Adam, Batch, FlatModels, Layout, Workspace, gradient_step, td_loss
from sb3_pcdqn.dqn.policies import DuelingHead

OBS, ACTIONS = 5, 4


def _head(net_arch: list[int], dueling: bool, seed: int) -> DuelingHead:
    th.manual_seed(seed)
    return DuelingHead(OBS, ACTIONS, net_arch, [], nn.ReLU, dueling)


def _flat(heads: list[DuelingHead], layout: Layout) -> FlatModels:
    rows = [th.cat([p.detach().reshape(-1) for p in head.parameters()]) for head in heads]
    return FlatModels(layout, th.stack(rows))


def _batch(models: int, rows: int, seed: int) -> Batch:
    g = th.Generator().manual_seed(seed)
    shape = (models, rows, 1)
    return Batch(
        th.randn(models, rows, OBS, generator=g), th.randint(0, ACTIONS, shape, generator=g),
        th.randn(models, rows, OBS, generator=g), th.randn(shape, generator=g) * 3,
        (th.rand(shape, generator=g) < 0.3).float(), th.full(shape, 0.9), th.rand(shape, generator=g) + 0.1,
    )


def _layout(net_arch: list[int], dueling: bool) -> Layout:
    return Layout((OBS, *net_arch, ACTIONS + 1 if dueling else ACTIONS), dueling)


def test_mixer_gives_eq5_by_hand() -> None:
    # out = (V, A) = (2, 1, 3, -1, 5): mean A = 2, so Q = V + A - 2 = (1, 3, -1, 5)
    mixer = Layout((3, 5), True).mixer()
    assert mixer is not None
    q = th.tensor([[2.0, 1.0, 3.0, -1.0, 5.0]]) @ mixer
    th.testing.assert_close(q, th.tensor([[1.0, 3.0, -1.0, 5.0]]))
    assert Layout((3, 4), False).mixer() is None


def test_td_loss_by_hand() -> None:
    # two rows, 2 actions; Q_target(s') = (1, 4) and (2, 0); Q_online(s') = (5, 0) and (0, 1)
    #   double:  a* = 0 and 1 -> next Q = 1 and 0;  max: next Q = 4 and 2
    #   row 0: r = 1, not done, discount .5 -> double y = 1.5, max y = 3
    #   row 1: r = -1, done                 -> y = -1 either way
    # current Q = (1, -3): double td = (.5, 2), Huber = (.125, 1.5), weights (1, .5) -> loss (.125 + .75) / 2
    batch = Batch(th.zeros(2, 1), th.zeros(2, 1, dtype=th.long), th.zeros(2, 1), th.tensor([[1.0], [-1.0]]),
                  th.tensor([[0.0], [1.0]]), th.tensor([[0.5], [0.5]]), th.tensor([[1.0], [0.5]]))
    current = th.tensor([[1.0], [-3.0]])
    next_target, next_online = th.tensor([[1.0, 4.0], [2.0, 0.0]]), th.tensor([[5.0, 0.0], [0.0, 1.0]])
    loss, td, target = td_loss(current, next_target, next_online, batch)
    th.testing.assert_close(target, th.tensor([[1.5], [-1.0]]))
    th.testing.assert_close(td, th.tensor([[0.5], [2.0]]))
    assert float(loss) == pytest.approx((0.125 + 0.75) / 2)
    _, _, target_max = td_loss(current, next_target, None, batch)
    th.testing.assert_close(target_max, th.tensor([[3.0], [-1.0]]))


@settings(max_examples=25, deadline=None)
@given(net_arch=st.sampled_from([[], [8], [8, 6]]), dueling=st.booleans(), double_q=st.booleans(),
       seed=st.integers(0, 2**16), max_grad_norm=st.sampled_from([0.05, 10.0]))
def test_gradient_step_matches_autograd_and_torch_adam(net_arch, dueling, double_q, seed, max_grad_norm) -> None:
    """Loss, TD errors and the updated parameters equal autograd + clip_grad_norm_ + torch.optim.Adam's."""
    layout = _layout(net_arch, dueling)
    online, target = _head(net_arch, dueling, seed), _head(net_arch, dueling, seed + 1)
    flat_online, flat_target = _flat([online], layout), _flat([target], layout)
    grads = FlatModels.zeros(layout, 1)
    adam = Adam(flat_online.flat, grads.flat)
    optimizer = th.optim.Adam(online.parameters(), lr=1e-2)
    for step in range(3):
        batch = _batch(1, 16, seed + step)
        out = gradient_step(layout, flat_online, flat_target, grads, adam, batch, np.array([1e-2]), double_q,
                            max_grad_norm, layout.mixer(), layout.picker())
        one = Batch(*(t[0] for t in batch))
        with th.no_grad():
            next_target = target(one.next_observations)
            next_online = online(one.next_observations) if double_q else None
        current = online(one.observations).gather(1, one.actions)
        loss, td, _ = td_loss(current, next_target, next_online, one)
        optimizer.zero_grad()
        loss.backward()
        th.nn.utils.clip_grad_norm_(online.parameters(), max_grad_norm)
        optimizer.step()
        assert float(out.loss[0]) == pytest.approx(loss.item(), rel=1e-5, abs=1e-6)
        th.testing.assert_close(out.td_error[0], td.detach().reshape(-1), rtol=1e-5, atol=1e-5)
        expected = th.cat([p.detach().reshape(-1) for p in online.parameters()])
        th.testing.assert_close(flat_online.flat[0], expected, rtol=1e-4, atol=1e-5)


def test_a_stacked_model_does_not_depend_on_the_others() -> None:
    """Model 1 of a stack of three takes bit-for-bit the steps it takes alone."""
    layout = _layout([16], True)
    heads = [_head([16], True, s) for s in range(3)]
    targets = [_head([16], True, 10 + s) for s in range(3)]
    runs = {}
    for members in ((0, 1, 2), (1,)):
        online = _flat([heads[i] for i in members], layout)
        target = _flat([targets[i] for i in members], layout)
        grads = FlatModels.zeros(layout, len(members))
        adam = Adam(online.flat, grads.flat)
        losses = []
        for step in range(5):
            full = _batch(3, 32, step)
            batch = Batch(*(t[list(members)] for t in full))
            out = gradient_step(layout, online, target, grads, adam, batch, np.full(len(members), 3e-3), True, 1.0,
                                layout.mixer(), layout.picker())
            losses.append(out.loss[members.index(1)].clone())
        runs[members] = (online.flat[members.index(1)].clone(), th.stack(losses))
    assert th.equal(runs[(0, 1, 2)][0], runs[(1,)][0])
    assert th.equal(runs[(0, 1, 2)][1], runs[(1,)][1])


@pytest.mark.parametrize("double_q", [True, False])
def test_a_workspace_changes_no_bit(double_q) -> None:
    """Steps writing their intermediates into kept buffers equal steps that allocate them, bit for bit,
    also when the batch size changes between steps (the buffers are made again)."""
    layout = _layout([16, 8], True)
    runs = []
    for workspace in (None, Workspace()):
        online = _flat([_head([16, 8], True, s) for s in range(2)], layout)
        target = _flat([_head([16, 8], True, 10 + s) for s in range(2)], layout)
        grads = FlatModels.zeros(layout, 2)
        adam = Adam(online.flat, grads.flat)
        losses = []
        for step, rows in enumerate((32, 32, 12, 32)):
            out = gradient_step(layout, online, target, grads, adam, _batch(2, rows, step), np.full(2, 3e-3),
                                double_q, 1.0, layout.mixer(), layout.picker(), workspace=workspace)
            losses.append(th.cat([out.loss, out.td_error.reshape(-1)]))
        runs.append((online.flat.clone(), th.cat(losses)))
    assert th.equal(runs[0][0], runs[1][0])
    assert th.equal(runs[0][1], runs[1][1])


def test_adam_rows_take_their_own_learning_rate() -> None:
    params = th.zeros(2, 3)
    grads = th.ones(2, 3)
    adam = Adam(params, grads)
    adam.step(np.array([0.1, 0.0]))
    # first step: m / (1 - b1) = g, v / (1 - b2) = g^2, so the step is lr * g / (|g| + eps) = lr
    th.testing.assert_close(params[0], th.full((3,), -0.1))
    th.testing.assert_close(params[1], th.zeros(3))
    th.testing.assert_close(adam.steps, th.tensor([1.0, 1.0]))


# ------------------------------------------------------------------------------------------ binding
def _model(**kwargs) -> PCDQN:
    env = make_minefield_vec_env(n_worlds=1, seed=0, size=8, n_agents=2, n_mines=3)
    return PCDQN("MlpPolicy", env, learning_starts=50, batch_size=16, seed=0, policy_kwargs={"net_arch": [16]},
                 **kwargs)


def test_layout_of_covers_the_default_network_only() -> None:
    assert layout_of(_model().q_net) == Layout((32, 16, 9), True)  # 32 observations, 8 actions
    tanh = PCDQN("MlpPolicy", _model().env, policy_kwargs={"net_arch": [16], "activation_fn": nn.Tanh})
    assert layout_of(tanh.q_net) is None and FlatPolicies.bind([tanh.policy]) is None
    streams = PCDQN("MlpPolicy", _model().env, policy_kwargs={"net_arch": [16], "dueling_net_arch": [4]})
    assert layout_of(streams.q_net) is None
    sgd = PCDQN("MlpPolicy", _model().env, policy_kwargs={"net_arch": [16], "optimizer_class": th.optim.SGD})
    assert FlatPolicies.bind([sgd.policy]) is None


def test_bound_modules_share_the_flat_memory() -> None:
    model = _model()
    model.learn(total_timesteps=120)
    flat = model._flat_policy()
    assert flat is not None
    first = next(model.q_net.parameters())
    with th.no_grad():
        first.add_(1.0)
    assert th.equal(flat.online.views[0][0], first)
    state = model.policy.optimizer.state[first]
    assert state["exp_avg"].data_ptr() == flat.adam.exp_avg.data_ptr()


def test_adam_state_survives_save_load_and_a_second_learn(tmp_path) -> None:
    model = _model()
    model.learn(total_timesteps=150)
    steps = model._n_updates
    assert steps > 0
    model.learn(total_timesteps=40, reset_num_timesteps=False)
    flat = model._flat_policy()
    assert flat is not None and float(flat.adam.steps[0]) == model._n_updates > steps
    model.save(tmp_path / "m.zip")
    loaded = PCDQN.load(tmp_path / "m.zip", env=model.env)
    param = next(loaded.q_net.parameters())
    assert float(loaded.policy.optimizer.state[param]["step"]) == model._n_updates
    original = model.policy.optimizer.state[next(model.q_net.parameters())]
    th.testing.assert_close(loaded.policy.optimizer.state[param]["exp_avg_sq"], original["exp_avg_sq"])
    rebound = loaded._flat_policy()
    assert rebound is not None and float(rebound.adam.steps[0]) == model._n_updates


def test_greedy_actions_equal_the_policy_s() -> None:
    model = _model()
    model.learn(total_timesteps=120)
    obs = np.random.default_rng(0).uniform(-1, 1, (50, 32)).astype(np.float32)
    expected, _ = model.policy.predict(obs, deterministic=True)
    np.testing.assert_array_equal(model._greedy(obs), expected)


def test_an_unbound_policy_trains_by_autograd_with_the_same_loss() -> None:
    """The same batch gives the same loss on the closed-form path and on the autograd path."""
    bound, plain = _model(), _model()
    bound.learn(total_timesteps=60)
    plain.learn(total_timesteps=60)
    data = bound.replay_buffer.sample(16, beta=0.4)
    batch = Batch(data.observations, data.actions, data.next_observations, data.rewards, data.dones,
                  data.discounts, data.weights)
    plain.policy.load_state_dict(bound.policy.state_dict())
    loss_autograd, td_autograd = plain._autograd_step(batch)
    flat = bound._flat_policy()
    assert flat is not None
    out = flat.step(Batch(*(t.unsqueeze(0) for t in batch)), np.array([0.0]), True, 10.0)
    assert float(out.loss[0]) == pytest.approx(loss_autograd, rel=1e-5)
    th.testing.assert_close(out.td_error[0], td_autograd, rtol=1e-5, atol=1e-6)
