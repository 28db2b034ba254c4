"""The learner core (sb3_pcdqn.dqn.engine, heads, networks, stacked): hand-computed losses, the closed-form
kernel against the autograd reference, row independence, Adam against torch's, and the S = 1 binding."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn

from sb3_pcdqn import PCDQN, make_minefield_vec_env
from sb3_pcdqn.dqn.engine import Engine
from sb3_pcdqn.dqn.heads import Batch, ExpectedValue, Quantiles
from sb3_pcdqn.dqn.networks import AutogradNetwork, MLPKernel, MLPLayout, mlp_layout
from sb3_pcdqn.dqn.policies import DuelingQNetwork, eq5_mixer
from sb3_pcdqn.dqn.stacked import ModelStack, StackedAdam

OBS, ACTIONS = 5, 4


# ------------------------------------------------------------------------------------ heads by hand
def test_mixer_gives_eq5_by_hand() -> None:
    # out = (V, A) = (2, 1, 3, -1, 5): mean A = 2, so Q = V + A - 2 = (1, 3, -1, 5)
    q = th.tensor([[2.0, 1.0, 3.0, -1.0, 5.0]]) @ eq5_mixer(4)
    th.testing.assert_close(q, th.tensor([[1.0, 3.0, -1.0, 5.0]]))


def _hand_batch() -> Batch:
    # one model, two rows: r = (1, -1), done = (0, 1), discount .5, weights (1, .5)
    col = lambda *v: th.tensor(v).view(1, 2, 1)  # noqa: E731
    return Batch(th.zeros(1, 2, 1), th.zeros(1, 2, 1, dtype=th.long), th.zeros(1, 2, 1), col(1.0, -1.0),
                 col(0.0, 1.0), col(0.5, 0.5), col(1.0, 0.5))


def test_expected_value_loss_by_hand() -> None:
    # Q_target(s') = (1, 4) and (2, 0); Q_online(s') = (5, 0) and (0, 1)
    #   double:  a* = 0 and 1 -> next Q = 1 and 0;  max: next Q = 4 and 2
    #   row 0: r = 1, not done -> double y = 1 + .5 * 1 = 1.5, max y = 3;  row 1: done -> y = -1
    # current Q = (1, -3): double td = (.5, 2), Huber = (.125, 1.5), weights (1, .5) -> loss (.125 + .75) / 2
    head, batch = ExpectedValue(), _hand_batch()
    next_target, next_online = th.tensor([[[1.0, 4.0], [2.0, 0.0]]]), th.tensor([[[5.0, 0.0], [0.0, 1.0]]])
    target = head.target(next_target, next_online, batch)
    th.testing.assert_close(target, th.tensor([[[1.5], [-1.0]]]))
    th.testing.assert_close(head.target(next_target, None, batch), th.tensor([[[3.0], [-1.0]]]))
    loss, td = head.loss(th.tensor([[[1.0], [-3.0]]]), target, batch.weights)
    th.testing.assert_close(td, th.tensor([[0.5, 2.0]]))
    assert float(loss[0]) == pytest.approx((0.125 + 0.75) / 2)


def test_quantile_loss_by_hand() -> None:
    # N = 2: tau = (1/4, 3/4). One row, theta = (0, 2), target quantiles y = (1, 1) (r = 1, done).
    #   u_ij = y_j - theta_i: i = 0: (1, 1); i = 1: (-1, -1)
    #   Huber(1) = .5; rho_0 = |1/4 - 0| * .5 = .125 each; rho_1 = |3/4 - 1| * .5 = .125 each
    #   sample loss = sum_i mean_j rho_ij = .125 + .125 = .25; weight 2 -> model loss .5
    head = Quantiles(2)
    current = th.tensor([[[0.0, 2.0]]])
    target = th.tensor([[[1.0, 1.0]]])
    loss, per_sample = head.loss(current, target, th.tensor([[[2.0]]]))
    assert float(loss[0]) == pytest.approx(0.5)
    th.testing.assert_close(per_sample, th.tensor([[0.25]]))
    # asymmetric case: theta = (0, 0), y = (3, 3): u = 3 everywhere, Huber(3) = 2.5
    #   rho_0 = 1/4 * 2.5, rho_1 = 3/4 * 2.5 -> sample loss 2.5
    loss, _ = head.loss(th.zeros(1, 1, 2), th.full((1, 1, 2), 3.0), th.ones(1, 1, 1))
    assert float(loss[0]) == pytest.approx(2.5)


def test_quantile_target_takes_the_best_mean_and_bootstraps_each_quantile() -> None:
    # two actions x 2 quantiles; online means (1, 2) -> a* = 1; target's quantiles of action 1: (4, 6)
    head = Quantiles(2)
    batch = Batch(*(t[:, :1] for t in _hand_batch()))  # row 0: r = 1, not done, discount .5
    next_online = th.tensor([[[[0.0, 2.0], [1.0, 3.0]]]])  # (1, 1, A=2, N=2)
    next_target = th.tensor([[[[9.0, 9.0], [4.0, 6.0]]]])
    th.testing.assert_close(head.target(next_target, next_online, batch), th.tensor([[[3.0, 4.0]]]))
    th.testing.assert_close(head.target(next_target, None, batch), th.tensor([[[5.5, 5.5]]]))  # max: action 0
    th.testing.assert_close(head.q_values(next_online), th.tensor([[[1.0, 2.0]]]))


# ------------------------------------------------------------------------ kernel against reference
def _networks(net_arch: list[int], dueling: bool, n_quantiles: int | None, seeds: list[int]) -> list[DuelingQNetwork]:
    from gymnasium import spaces
    from stable_baselines3.common.torch_layers import FlattenExtractor

    obs_space = spaces.Box(-1.0, 1.0, (OBS,), np.float32)
    nets = []
    for seed in seeds:
        th.manual_seed(seed)
        nets.append(DuelingQNetwork(obs_space, spaces.Discrete(ACTIONS), FlattenExtractor(obs_space), OBS,
                                    net_arch, nn.ReLU, dueling=dueling, n_quantiles=n_quantiles))
    return nets


def _stacked(nets: list[nn.Module]) -> list[th.Tensor]:
    return [th.stack(ps).detach().requires_grad_(True) for ps in zip(*(n.parameters() for n in nets))]


@settings(max_examples=30, deadline=None)
@given(net_arch=st.sampled_from([[], [8], [8, 6]]), dueling=st.booleans(), n_quantiles=st.sampled_from([None, 1, 3]),
       S=st.integers(1, 3), B=st.integers(1, 9), seed=st.integers(0, 2**16))
def test_the_kernel_equals_the_autograd_reference(net_arch, dueling, n_quantiles, S, B, seed) -> None:
    """Outputs and d loss / d params of the closed-form kernel equal the reference's (vmap + autograd of the
    policy's own module) on random networks, batches and S, with and without the s' pass."""
    nets = _networks(net_arch, dueling, n_quantiles, [seed + s for s in range(S)])
    layout = mlp_layout(nets[0])
    assert layout is not None
    kernel, reference = MLPKernel(layout), AutogradNetwork(nets[0])
    params = _stacked(nets)
    g = th.Generator().manual_seed(seed)
    x, x_next = th.randn(S, B, OBS, generator=g), th.randn(S, B, OBS, generator=g)
    out_k, next_k, tape_k = kernel.forward_train(params, x, x_next)
    out_r, next_r, tape_r = reference.forward_train(params, x, x_next)
    th.testing.assert_close(out_k, out_r.detach(), rtol=1e-5, atol=1e-5)
    th.testing.assert_close(next_k, next_r, rtol=1e-5, atol=1e-5)
    th.testing.assert_close(kernel.forward(params, x), out_k, rtol=1e-6, atol=1e-6)
    grad_out = th.randn(out_k.shape, generator=g)
    grads_k = [th.zeros_like(p) for p in params]
    grads_r = [th.zeros_like(p) for p in params]
    kernel.backward(tape_k, grad_out, grads_k)
    reference.backward(tape_r, grad_out, grads_r)
    for a, b in zip(grads_k, grads_r):
        th.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


def test_the_reference_covers_what_the_kernel_does_not() -> None:
    env = make_minefield_vec_env(n_worlds=1, seed=0, size=8, n_agents=2, n_mines=3)
    tanh = PCDQN("MlpPolicy", env, policy_kwargs={"net_arch": [16], "activation_fn": nn.Tanh})
    with_streams = PCDQN("MlpPolicy", env, policy_kwargs={"net_arch": [16], "dueling_net_arch": [4]})
    assert mlp_layout(tanh.q_net) is None and mlp_layout(with_streams.q_net) is None
    assert isinstance(tanh.engine.network, AutogradNetwork)
    assert isinstance(with_streams.engine.network, AutogradNetwork)
    assert mlp_layout(_model().q_net) == MLPLayout((32, 16, 9), 8, True)  # 32 observations, 8 actions


# ------------------------------------------------------------------------------------ Adam and rows
def test_adam_rows_take_their_own_learning_rate_and_step_count() -> None:
    params, grads = th.zeros(2, 3), th.ones(2, 3)
    steps = [[th.tensor(0.0)], [th.tensor(4.0)]]
    adam = StackedAdam([params], [grads], [th.zeros(2, 3)], [th.zeros(2, 3)], steps, (0.9, 0.999), 1e-8)
    adam.step(np.array([0.1, 0.0]), [0, 1])
    # first step of row 0: m / (1 - b1) = g, v / (1 - b2) = g^2, so the step is lr * g / (|g| + eps) = lr
    th.testing.assert_close(params[0], th.full((3,), -0.1))
    th.testing.assert_close(params[1], th.zeros(3))
    assert [float(steps[0][0]), float(steps[1][0])] == [1.0, 5.0]
    adam.step(np.array([0.1, 0.1]), [1])  # row 0 not stepped
    th.testing.assert_close(params[0], th.full((3,), -0.1))
    assert float(steps[0][0]) == 1.0


def test_stacked_adam_is_torch_s_fused_adam_bit_for_bit() -> None:
    net = _networks([8], True, None, [0])[0]
    twin = _networks([8], True, None, [0])[0]
    optimizer = th.optim.Adam(twin.parameters(), lr=3e-3, fused=True)
    stack = ModelStack.bind(net, _networks([8], True, None, [1])[0], th.optim.Adam(net.parameters(), lr=3e-3))
    g = th.Generator().manual_seed(0)
    for _ in range(4):
        grads = [th.randn(p.shape, generator=g) for p in twin.parameters()]
        for buffer, grad, p in zip(stack.grads, grads, twin.parameters()):
            buffer[0].copy_(grad)
            p.grad = grad.clone()
        stack.optimizer.step(np.array([3e-3]), [0])
        optimizer.step()
    for a, b in zip(net.parameters(), twin.parameters()):
        assert th.equal(a, b)


@pytest.mark.parametrize("S", [2, 3, 10])
def test_whole_tensor_adam_equals_adam_row_by_row(S: int) -> None:
    """A pack's Adam steps the parameters whose rows are a multiple of ALIGN elements as whole (S, ...) tensors
    when every row steps together: parameters, moments and step counts stay bit-identical to the row-by-row
    update, with rows of every length (1, 3, 8, 35: the fused kernel's scalar tail; 64, 256 x 34: vectors),
    and after a step of only some rows (row by row) and one at several rates."""
    from sb3_pcdqn.dqn.stacked import ALIGN

    shapes = [(256, 34), (256,), (1, 256), (1,), (8, 256), (8,), (3,), (5, 7), (ALIGN,)]
    g = th.Generator().manual_seed(S)

    def adam(whole: bool) -> tuple[StackedAdam, list[th.Tensor], list[th.Tensor], th.Tensor]:
        params = [th.randn(S, *shape, generator=th.Generator().manual_seed(1)) for shape in shapes]
        sizes = [int(np.prod(shape)) for shape in shapes]
        bounds = np.cumsum([0, *sizes]).tolist()
        flat = th.zeros(S, bounds[-1])  # strided column blocks of one buffer, as ModelStack lays them out
        grads = [flat[:, a:b].view(S, *shape) for a, b, shape in zip(bounds[:-1], bounds[1:], shapes)]
        moments = [th.zeros_like(p) for p in params], [th.zeros_like(p) for p in params]
        table = th.zeros(S, len(shapes))
        steps = [list(row.unbind(0)) for row in table]
        stacked = StackedAdam(params, grads, *moments, steps, (0.9, 0.999), 1e-8, table if whole else None)
        return stacked, params + moments[0] + moments[1], grads, table

    ours, theirs = adam(True), adam(False)
    assert ours[0].whole is not None and theirs[0].whole is None
    everyone, rates = list(range(S)), np.full(S, 2e-3)
    schedule = [(everyone, rates)] * 3 + [([0], rates), (everyone, rates), (everyone, rates)]
    schedule += [(everyone, np.linspace(1e-3, 2e-3, S))] * 2
    for rows, lr in schedule:
        for grad_a, grad_b in zip(ours[2], theirs[2]):
            grad_a.copy_(th.randn(grad_a.shape, generator=g) * 10.0 ** float(th.randint(-4, 2, (1,), generator=g)))
            grad_b.copy_(grad_a)
        ours[0].step(lr, rows)
        theirs[0].step(lr, rows)
        for a, b in zip(ours[1], theirs[1]):
            assert th.equal(a, b)
        assert th.equal(ours[3], theirs[3])
    whole = ours[0].whole
    assert whole is not None and [float(c) for c in whole.counters] == [3.0] * len(whole.counters)  # ran 3 times


# ------------------------------------------------------------------------------------- the binding
def _model(**kwargs) -> PCDQN:
    env = make_minefield_vec_env(n_worlds=1, seed=0, size=8, n_agents=2, n_mines=3)
    kwargs.setdefault("policy_kwargs", {"net_arch": [16]})
    return PCDQN("MlpPolicy", env, learning_starts=50, batch_size=16, seed=0, **kwargs)


def test_one_model_s_engine_is_its_own_tensors() -> None:
    model = _model()
    model.learn(total_timesteps=120)
    stack = model.engine.stack
    first = next(model.q_net.parameters())
    assert stack.online[0].data_ptr() == first.data_ptr()
    state = model.policy.optimizer.state[first]
    assert stack.exp_avg[0].data_ptr() == state["exp_avg"].data_ptr()
    assert stack.steps[0][0] is state["step"] and float(state["step"]) == model._n_updates


def test_adam_state_survives_save_load_and_a_second_learn(tmp_path) -> None:
    model = _model()
    model.learn(total_timesteps=150)
    steps = model._n_updates
    assert steps > 0
    model.learn(total_timesteps=40, reset_num_timesteps=False)
    assert float(model.engine.stack.steps[0][0]) == model._n_updates > steps
    model.save(tmp_path / "m.zip")
    loaded = PCDQN.load(tmp_path / "m.zip", env=model.env)
    param = next(loaded.q_net.parameters())
    assert float(loaded.policy.optimizer.state[param]["step"]) == model._n_updates
    original = model.policy.optimizer.state[next(model.q_net.parameters())]
    th.testing.assert_close(loaded.policy.optimizer.state[param]["exp_avg_sq"], original["exp_avg_sq"])
    assert float(loaded.engine.stack.steps[0][0]) == model._n_updates
    loaded.learn(total_timesteps=30, reset_num_timesteps=False)  # trains on, from the loaded state
    assert float(loaded.policy.optimizer.state[param]["step"]) > model._n_updates


def test_greedy_actions_equal_the_policy_s() -> None:
    for kwargs in ({}, {"distributional": True, "n_quantiles": 5}):
        model = _model(**kwargs)
        model.learn(total_timesteps=120)
        obs = np.random.default_rng(0).uniform(-1, 1, (50, 32)).astype(np.float32)
        expected, _ = model.policy.predict(obs, deterministic=True)
        np.testing.assert_array_equal(model.engine.greedy(obs[None])[0], expected)


def test_the_kernel_and_the_reference_train_alike() -> None:
    """The same model trained with the closed-form kernel and with the autograd reference stays close."""
    kernel, reference = _model(), _model()
    reference.learn(total_timesteps=10)
    kernel.learn(total_timesteps=10)
    reference.attach(Engine.of([reference], kernel=False), 0)
    kernel.learn(total_timesteps=200, reset_num_timesteps=False)
    reference.learn(total_timesteps=200, reset_num_timesteps=False)
    assert isinstance(reference.engine.network, AutogradNetwork) and isinstance(kernel.engine.network, MLPKernel)
    assert reference._n_updates == kernel._n_updates > 50
    assert any(not th.equal(a, b) for a, b in zip(kernel.q_net.parameters(), reference.q_net.parameters()))
    for a, b in zip(kernel.q_net.parameters(), reference.q_net.parameters()):
        th.testing.assert_close(a, b, rtol=1e-3, atol=1e-4)


@pytest.mark.parametrize("kwargs", [{}, {"dueling": False}, {"prioritized": False, "double_q": False}])
def test_a_distributional_pcdqn_learns_and_saves(tmp_path, kwargs) -> None:
    model = _model(distributional=True, n_quantiles=7, **kwargs)
    assert model.q_net.outputs(th.zeros(3, 32)).shape == (3, 8, 7)
    model.learn(total_timesteps=300)
    assert model._n_updates > 0
    model.save(tmp_path / "qr.zip")
    loaded = PCDQN.load(tmp_path / "qr.zip")
    assert loaded.distributional and loaded.q_net.n_quantiles == 7
    obs = np.zeros((4, 32), dtype=np.float32)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_another_optimizer_steps_the_policy_itself() -> None:
    """An optimizer the stacked Adam does not run (SGD here) is the policy's own: one step of plain SGD
    moves every parameter by -lr * its gradient, and no Adam state appears."""
    model = _model(learning_rate=0.5, max_grad_norm=1e9,
                   policy_kwargs={"net_arch": [16], "optimizer_class": th.optim.SGD})
    model.learn(total_timesteps=60)  # past learning_starts: a few steps
    before = [p.detach().clone() for p in model.q_net.parameters()]
    engine = model.engine
    model.train(gradient_steps=1, batch_size=16)
    grads = [g[0] for g in engine.stack.grads]
    for old, new, grad in zip(before, model.q_net.parameters(), grads):
        th.testing.assert_close(new.detach(), old - 0.5 * grad)
    assert not any(model.policy.optimizer.state.values())
    packed_error = pytest.raises(ValueError, match="Adam")
    with packed_error:
        Engine.of([model, _model(policy_kwargs={"net_arch": [16], "optimizer_class": th.optim.SGD})])
