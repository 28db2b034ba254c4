"""The size of the network a run config describes, counted from its widths without building it: the
layer chains (the learner's :attr:`~.learners.Learner.chains`), the numbers a saved ``policy.pth`` holds
(:func:`saved_numbers`, which bounds how much of it :mod:`.saved_model` reads) and one forward pass's cost
(:func:`network_cost`, which bounds an evaluation step in :mod:`.evaluate`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sb3_pcdqn.envs.config import MinefieldConfig
from sb3_pcdqn.experiments.schema.learners import Learner


def saved_numbers(learner: Learner, task: MinefieldConfig, kwargs: Mapping[str, Any]) -> int:
    """The numbers a saved ``policy.pth`` of this network holds: every layer's weights and biases, of the
    online and the target network."""
    return 2 * sum(a * b + b for chain in learner.chains(task, kwargs) for a, b in zip(chain, chain[1:]))


def network_cost(learner: Learner, task: MinefieldConfig, kwargs: Mapping[str, Any]) -> tuple[int, int]:
    """(multiply-adds, widest layer output) of one forward pass of one observation through the online
    network the config describes."""
    chains = learner.chains(task, kwargs)
    macs = sum(a * b for chain in chains for a, b in zip(chain, chain[1:]))
    return macs, max(w for chain in chains for w in chain)
