"""``FingerPOMDPVectorEnv``: N Finger episodes stepped in one call into Rust."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native
from .env import GRID, N_LEGAL_PAIRS, check_belief_layout, observation_spaces
from .errors import InvalidActionError, ShapeError



def reset_seeds(
    env: VectorEnv, seed: int | Sequence[int | None] | None, options: dict[str, Any] | None
) -> list[int | None]:
    """The seed of each sub-environment for ``env.reset(seed=seed)``, the rule both vector envs
    follow: an integer ``s`` seeds environment ``i`` with ``s + i``; a sequence gives one seed
    (or ``None``) per environment; ``None`` continues each environment's stream, or, on the
    first reset of an environment never seeded, draws a root from fresh entropy. Reseeds
    ``env.np_random`` as Gymnasium's ``VectorEnv.reset`` does, refuses options, and marks
    ``env`` as seeded (its ``_seeded`` flag)."""
    if isinstance(seed, (int, np.integer)) or seed is None:
        VectorEnv.reset(env, seed=None if seed is None else int(seed))
    else:
        VectorEnv.reset(env, seed=None)
    if options:
        raise ValueError(f"unknown reset options {sorted(options)}: the vector env takes none")
    n = env.num_envs
    if seed is None:
        if env._seeded:
            seeds: list[int | None] = [None] * n
        else:
            root = int(env.np_random.integers(0, 2**63))
            seeds = [root + i for i in range(n)]
    elif isinstance(seed, (int, np.integer)):
        seeds = [int(seed) + i for i in range(n)]
    else:
        seeds = list(seed)
        if len(seeds) != n:
            raise ShapeError(f"{len(seeds)} seeds for {n} environments")
    env._seeded = True
    return seeds

class FingerPOMDPVectorEnv(VectorEnv):
    """``num_envs`` Finger episodes, each with its exact belief, stepped by one Rust call.

    The spaces are those of ``FingerPOMDPEnv`` batched (``obs`` ``[N, 2]``, ``belief``
    ``[N, 41, 41]`` or ``[N, 494]``). Autoreset is Gymnasium 1.x's default, next-step: the
    step on which an episode ends returns its last observation with ``terminated`` or
    ``truncated`` set; the next ``step`` resets that environment instead of stepping it (its
    action is ignored) and returns the new episode's first observation with reward 0.

    ``reset(seed=s)`` seeds environment ``i`` with ``s + i``, as Gymnasium's own vector envs
    do, so environment ``i`` plays exactly the episodes of ``FingerPOMDPEnv`` (and of Rust's
    ``FingerEnv``) seeded with ``s + i``. ``info`` holds ``x_l`` and ``x_r`` (with Gymnasium's
    ``_x_l`` / ``_x_r`` masks).

    With ``copy=False`` the arrays returned are read-only views of the env's own buffers,
    overwritten in place by the next call (no copy at all); with ``copy=True`` (the default, as
    in Gymnasium) each call returns copies.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, belief: str | None = None, copy: bool = True, **kwargs: Any) -> None:
        if kwargs:
            raise TypeError(f"unexpected arguments {sorted(kwargs)}")
        self.num_envs = int(num_envs)
        if self.num_envs < 1:
            raise ShapeError(f"num_envs must be at least 1, not {num_envs!r}")
        self.belief_layout = check_belief_layout(belief)
        self.copy = copy
        self._batch = _native.FingerBatch(self.num_envs, "none" if belief is None else belief, True)
        self.single_observation_space = observation_spaces(belief)
        self.single_action_space = spaces.Discrete(4)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        n = self.num_envs
        self._obs = np.zeros((n, 2), np.int64)
        if belief is None:
            self._belief = None
        else:
            self._belief = np.zeros((n, GRID, GRID) if belief == "grid" else (n, N_LEGAL_PAIRS), np.float32)
        self._reward = np.zeros(n, np.float64)
        self._terminated = np.zeros(n, np.bool_)
        self._truncated = np.zeros(n, np.bool_)
        self._bumps = np.zeros((n, 2), np.int64)
        self._mask = np.ones(n, np.bool_)
        self._actions = np.zeros(n, np.int64)
        self._seeded = False
        # With copy=False the caller gets read-only views of the buffers: Rust may then skip
        # rewriting a belief row that did not change (`reuse=True`), which is only right if
        # nobody else writes to the buffer.
        self._views = tuple(_read_only(a) for a in self._outputs())
        self._mask.flags.writeable = False

    def _outputs(self) -> tuple:
        return (self._obs, self._belief, self._reward, self._terminated, self._truncated, self._bumps)

    def _observation(self) -> Any:
        obs_v, belief_v = self._views[0], self._views[1]
        obs = self._obs.copy() if self.copy else obs_v
        if self._belief is None:
            return obs
        belief = self._belief.copy() if self.copy else belief_v
        return {"obs": obs, "belief": belief}

    def _info(self) -> dict[str, Any]:
        bumps = self._bumps.copy() if self.copy else self._views[5]
        return {"x_l": bumps[:, 0], "_x_l": self._mask, "x_r": bumps[:, 1], "_x_r": self._mask}

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        for i, s in enumerate(reset_seeds(self, seed, options)):
            self._batch.reset(i, s, None, *self._outputs())
        return self._observation(), self._info()

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = np.asarray(actions)
        if a.shape != (self.num_envs,):
            raise ShapeError(f"expected {self.num_envs} actions, got an array of shape {a.shape}")
        if a.dtype.kind not in "iu":
            raise InvalidActionError(f"actions must be integers, not {a.dtype}", action=actions)
        if a.dtype.kind == "u" and a.size and a.max() > np.iinfo(np.int64).max:
            raise InvalidActionError("actions out of range: the Finger domain has actions 0..4", action=actions)
        if a.dtype != np.int64 or not a.flags.c_contiguous:
            np.copyto(self._actions, a, casting="unsafe")
            a = self._actions
        self._batch.step(a, *self._outputs(), reuse=True)
        reward = self._reward.copy() if self.copy else self._views[2]
        terminated = self._terminated.copy() if self.copy else self._views[3]
        truncated = self._truncated.copy() if self.copy else self._views[4]
        return self._observation(), reward, terminated, truncated, self._info()

    # Privileged and diagnostic accessors (not part of the Gymnasium API).

    def state(self, index: int) -> tuple[int, int, int, int]:
        """The true state ``(θ, x_c, x_l, x_r)`` of environment ``index``."""
        return self._batch.state(index)

    def belief_grid(self, index: int) -> np.ndarray | None:
        """The exact belief of environment ``index`` as a new 41 × 41 ``float64`` array."""
        return self._batch.belief_grid(index)

    def close_extras(self, **kwargs: Any) -> None:
        pass


def _read_only(a: np.ndarray | None) -> np.ndarray | None:
    if a is None:
        return None
    v = a.view()
    v.flags.writeable = False
    return v
