"""The size of the network a run config describes, counted from its widths without building it: the
layer chains (:func:`network_chains`), the numbers a saved ``policy.pth`` holds (:func:`saved_numbers`,
which bounds how much of it :mod:`.saved_model` reads) and one forward pass's cost (:func:`network_cost`,
which bounds an evaluation step in :mod:`.evaluate`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sb3_pcdqn.envs.config import MinefieldConfig


def quantiles(kwargs: Mapping[str, Any]) -> int:
    """Outputs per action of the configured network: ``n_quantiles`` for a distributional one (qrdqn, or
    pcdqn with ``distributional``), else 1."""
    return int(kwargs.get("n_quantiles", 1)) if kwargs.get("distributional", "n_quantiles" in kwargs) else 1


def network_chains(task: MinefieldConfig, kwargs: Mapping[str, Any]) -> list[list[int]]:
    """The online network the config describes, as chains of layer widths: the trunk (from the observation),
    then the Q head, the fused dueling head (advantages and value in one layer), or the two dueling streams."""
    trunk = [task.obs_dim, *kwargs["net_arch"]]
    n = quantiles(kwargs)
    out = task.n_actions * n
    if kwargs.get("dueling") and kwargs.get("dueling_net_arch"):
        return [trunk, [trunk[-1], *kwargs["dueling_net_arch"], out], [trunk[-1], *kwargs["dueling_net_arch"], n]]
    if kwargs.get("dueling"):
        return [trunk, [trunk[-1], out + n]]
    return [trunk, [trunk[-1], out]]


def saved_numbers(task: MinefieldConfig, kwargs: Mapping[str, Any]) -> int:
    """The numbers a saved ``policy.pth`` of this network holds: every layer's weights and biases, of the
    online and the target network."""
    return 2 * sum(a * b + b for chain in network_chains(task, kwargs) for a, b in zip(chain, chain[1:]))


def network_cost(task: MinefieldConfig, kwargs: Mapping[str, Any]) -> tuple[int, int]:
    """(multiply-adds, widest layer output) of one forward pass of one observation through the online
    network the config describes (:func:`network_chains`)."""
    chains = network_chains(task, kwargs)
    macs = sum(a * b for chain in chains for a, b in zip(chain, chain[1:]))
    return macs, max(w for chain in chains for w in chain)
