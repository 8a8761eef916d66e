"""``PomdpFileEnv`` and ``PomdpFileVectorEnv``: any discrete POMDP in Cassandra's ``.pomdp``
format as a Gymnasium environment, sampled from its model in Rust, with its exact belief."""

from __future__ import annotations

import os
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native
from .errors import InvalidActionError, ShapeError
from .env import action_index, episode_seed
from .vector import reset_seeds

DEFAULT_HORIZON = 200


def _model_text(path: str | os.PathLike[str] | None, text: str | None) -> str:
    if (path is None) == (text is None):
        raise ValueError("give the model as exactly one of path= (a .pomdp file) or text= (its contents)")
    if text is not None:
        return text
    with open(path, encoding="utf-8") as f:  # type: ignore[arg-type]
        return f.read()


def _spaces(batch: Any, belief: bool) -> tuple[spaces.Space, spaces.Space]:
    # Observation n_observations means "none yet": the first one of an episode.
    obs = spaces.Discrete(batch.n_observations + 1)
    if belief:
        obs = spaces.Dict({"obs": obs, "belief": spaces.Box(0.0, 1.0, (batch.n_states,), np.float32)})
    return obs, spaces.Discrete(batch.n_actions)


class PomdpFileEnv(gym.Env):
    """A ``.pomdp`` model, one episode at a time.

    An episode starts from a state drawn from the file's ``start:``. Each step draws the next
    state and the observation from the model's tables; the reward is the expected ``R(s, a)`` of
    the true state and the action (negated for ``values: cost``). ``terminated``: a state no
    action leaves and none rewards was reached; ``truncated``: ``horizon`` steps.

    Observation: ``Discrete(n_observations + 1)``, the last observation, with
    ``n_observations`` before the first action. With ``belief=True`` it is a ``Dict`` with
    ``"obs"`` and ``"belief"``, the exact Bayes-filter belief over the states (``float32``).
    ``info`` holds the privileged ``state`` and the episode's ``discounted_return`` so far.

    ``reset(seed=s)`` gives exactly the episode that ``pomdp_env::PomdpEnv::reset(Some(s))``
    gives in Rust. A malformed file raises ``PomdpParseError`` with ``.line``.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        path: str | os.PathLike[str] | None = None,
        *,
        text: str | None = None,
        horizon: int = DEFAULT_HORIZON,
        belief: bool = False,
    ) -> None:
        self._batch = _native.PomdpFileBatch(_model_text(path, text), 1, int(horizon), bool(belief), False)
        self.belief = bool(belief)
        self.horizon = int(horizon)
        self.discount = self._batch.discount
        self.state_names, self.action_names, self.observation_names = self._batch.names
        self.observation_space, self.action_space = _spaces(self._batch, self.belief)
        self.render_mode = None
        self._seeded = False

    def _buffers(self) -> tuple:
        belief = np.empty((1, self._batch.n_states), np.float32) if self.belief else None
        return (
            np.empty(1, np.int64),
            belief,
            np.empty(1, np.float64),
            np.empty(1, np.bool_),
            np.empty(1, np.bool_),
            np.empty(1, np.int64),
        )

    def _result(self, out: tuple) -> tuple[Any, dict[str, Any]]:
        obs = int(out[0][0])
        info = {"state": int(out[5][0]), "discounted_return": self._batch.discounted_return(0)}
        if self.belief:
            return {"obs": obs, "belief": out[1][0]}, info
        return obs, info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}: this env takes none")
        seed = episode_seed(self, seed)
        out = self._buffers()
        self._batch.reset(0, seed, *out)
        return self._result(out)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        a = action_index(action, int(self.action_space.n), "this model")
        out = self._buffers()
        self._batch.step(np.array([a], np.int64), *out)
        obs, info = self._result(out)
        return obs, float(out[2][0]), bool(out[3][0]), bool(out[4][0]), info

    def belief_array(self) -> np.ndarray:
        """The exact belief as a new ``float64`` array over the states."""
        return self._batch.belief(0)

    def reward(self, state: int, action: int) -> float:
        """The expected reward ``R(s, a)`` of the model."""
        return self._batch.reward(state, action)

    @property
    def elapsed_steps(self) -> int:
        """Steps taken in the current episode."""
        return self._batch.steps(0)


class PomdpFileVectorEnv(VectorEnv):
    """``num_envs`` episodes of one ``.pomdp`` model, stepped by one Rust call.

    The spaces are those of ``PomdpFileEnv`` batched. Autoreset is Gymnasium 1.x's default,
    next-step: the step that ends an episode returns its last observation with ``terminated``
    or ``truncated``; the next ``step`` starts that environment's next episode instead (its
    action is ignored) and returns the first observation with reward 0. ``reset(seed=s)``
    seeds environment ``i`` with ``s + i``, so that it plays the episodes of ``PomdpFileEnv``
    seeded with ``s + i``. ``info`` holds ``state`` (with Gymnasium's ``_state`` mask).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        path: str | os.PathLike[str] | None = None,
        *,
        text: str | None = None,
        horizon: int = DEFAULT_HORIZON,
        belief: bool = False,
        copy: bool = True,
    ) -> None:
        self.num_envs = int(num_envs)
        if self.num_envs < 1:
            raise ShapeError(f"num_envs must be at least 1, not {num_envs!r}")
        n = self.num_envs
        self._batch = _native.PomdpFileBatch(_model_text(path, text), n, int(horizon), bool(belief), True)
        self.belief = bool(belief)
        self.copy = copy
        self.discount = self._batch.discount
        self.single_observation_space, self.single_action_space = _spaces(self._batch, self.belief)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.render_mode = None
        self._obs = np.zeros(n, np.int64)
        self._belief = np.zeros((n, self._batch.n_states), np.float32) if self.belief else None
        self._reward = np.zeros(n, np.float64)
        self._terminated = np.zeros(n, np.bool_)
        self._truncated = np.zeros(n, np.bool_)
        self._state = np.zeros(n, np.int64)
        self._mask = np.ones(n, np.bool_)
        self._actions = np.zeros(n, np.int64)
        self._seeded = False

    def _outputs(self) -> tuple:
        return (self._obs, self._belief, self._reward, self._terminated, self._truncated, self._state)

    def _take(self, a: np.ndarray) -> np.ndarray:
        return a.copy() if self.copy else a

    def _observation(self) -> Any:
        obs = self._take(self._obs)
        if self._belief is None:
            return obs
        return {"obs": obs, "belief": self._take(self._belief)}

    def _info(self) -> dict[str, Any]:
        return {"state": self._take(self._state), "_state": self._mask}

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        for i, s in enumerate(reset_seeds(self, seed, options)):
            self._batch.reset(i, s, *self._outputs())
        return self._observation(), self._info()

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = np.asarray(actions)
        if a.shape != (self.num_envs,):
            raise ShapeError(f"expected {self.num_envs} actions, got an array of shape {a.shape}")
        if a.dtype.kind not in "iu":
            raise InvalidActionError(f"actions must be integers, not {a.dtype}", action=actions)
        if a.dtype.kind == "u" and a.size and a.max() > np.iinfo(np.int64).max:
            raise InvalidActionError("actions out of range", action=actions)
        np.copyto(self._actions, a, casting="unsafe")
        self._batch.step(self._actions, *self._outputs())
        return (
            self._observation(),
            self._take(self._reward),
            self._take(self._terminated),
            self._take(self._truncated),
            self._info(),
        )

    def belief_array(self, index: int) -> np.ndarray:
        """The exact belief of environment ``index`` as a new ``float64`` array."""
        return self._batch.belief(index)

    def close_extras(self, **kwargs: Any) -> None:
        pass
