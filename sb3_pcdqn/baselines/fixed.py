"""What the fixed-rule baselines share: built and run as a learner is, learning nothing.

A :class:`FixedRule` plays a :class:`~sb3_pcdqn.envs.vec_env.MinefieldVecEnv` by its :meth:`FixedRule.act`
and reports the trials through the same callbacks as a learner's ``learn``, so that its run folder,
``trials.csv`` and report rows are a learner's. Its ``model.zip`` holds no network, only a JSON member
saying what it is; ``evaluate`` refuses it. The planner (:mod:`.planner`) and the scripted policy
(:mod:`.scripted`) are the two.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import Logger, configure

from sb3_pcdqn.envs.records import finished_trials
from sb3_pcdqn.envs.vec_env import MinefieldVecEnv


class FixedRule:
    """A baseline that acts by a fixed rule (:meth:`act`), built as the registry builds a learner.

    :param policy: ignored (the registry passes ``"MlpPolicy"``).
    :param env: the VecEnv it plays.
    :param seed: recorded; a fixed rule draws nothing (the env's seed decides the layouts).
    """

    name = "fixed"
    member = "fixed.json"  # the zip member that says what it is
    note = "a fixed-rule baseline: no network, nothing learned"

    def __init__(self, policy: Any, env: MinefieldVecEnv, seed: int | None = None, device: str = "cpu",
                 policy_kwargs: dict[str, Any] | None = None, tensorboard_log: str | None = None,
                 verbose: int = 0) -> None:
        if not isinstance(env, MinefieldVecEnv):
            raise TypeError(f"the {self.name} baseline plays a MinefieldVecEnv, got {type(env).__name__}")
        del policy, policy_kwargs, tensorboard_log, device
        self.env, self.seed, self.verbose = env, seed, verbose
        self.device = "cpu"
        self.num_timesteps = 0
        self.trials_done = 0
        self._total_trials: int | None = None
        self._logger: Logger = configure(folder=None, format_strings=[])

    # ------------------------------------------------------------------ what callbacks read
    @property
    def total_trials(self) -> int | None:
        """The value of ``trials_done`` at which the current (or last) ``learn`` stops."""
        return self._total_trials

    def get_env(self) -> MinefieldVecEnv:
        return self.env

    @property
    def logger(self) -> Logger:
        return self._logger

    # ------------------------------------------------------------------ playing
    def act(self, observation: np.ndarray) -> np.ndarray:
        """One action per slot (K * N) for the env's current step; ``observation`` is the env's last."""
        raise NotImplementedError

    def predict(self, observation: Any = None, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """:meth:`act` on ``observation`` (SB3's ``predict``)."""
        return self.act(np.asarray(observation) if observation is not None else None), None  # type: ignore[arg-type]

    def learn(self, total_trials: int, callback: BaseCallback | list[BaseCallback] | None = None,
              tb_log_name: str = "fixed", progress_bar: bool = False) -> FixedRule:
        """Play ``total_trials`` trials (counted as a learner counts them: world-episodes that ended),
        calling ``callback`` as SB3's ``learn`` does (``locals["infos"]`` after every step)."""
        del tb_log_name, progress_bar
        callbacks = callback if isinstance(callback, list) else [callback] if callback is not None else []
        listener = CallbackList(callbacks)
        self._total_trials = self.trials_done + int(total_trials)
        listener.init_callback(self)  # type: ignore[arg-type]  # the attributes callbacks read are here
        observation = self.env.reset()
        listener.on_training_start({"total_timesteps": None}, {})
        while self.trials_done < self._total_trials:
            observation, _, dones, infos = self.env.step(self.act(np.asarray(observation)))
            self.num_timesteps += self.env.num_envs
            listener.update_locals({"infos": infos, "dones": dones})
            if not listener.on_step():
                break
            self.trials_done += len(finished_trials(infos))
        listener.on_training_end()
        return self

    # ------------------------------------------------------------------ saving
    def save(self, path: str | Path | io.BufferedIOBase) -> None:
        """A zip with :attr:`member` only: a fixed rule has no parameters to save."""
        data = {"learner": self.name, "network": None, "note": self.note}
        with zipfile.ZipFile(path, "w") as archive:
            archive.writestr(self.member, json.dumps(data, indent=2) + "\n")
