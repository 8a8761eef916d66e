"""``FingerPOMDPEnv``: the Finger domain as a Gymnasium environment, with its exact belief."""

from __future__ import annotations

import operator
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _native
from .errors import InvalidActionError, ShapeError

GRID = _native.GRID
N_LEGAL_PAIRS = _native.N_LEGAL_PAIRS
HORIZON = _native.HORIZON
LEGAL_PAIRS: list[tuple[int, int]] = list(_native.LEGAL_PAIRS)

BELIEF_LAYOUTS = (None, "grid", "compact")


def observation_spaces(belief: str | None) -> spaces.Space:
    """The observation space of one environment for a belief layout."""
    obs = spaces.MultiDiscrete([3, GRID], dtype=np.int64)
    if belief is None:
        return obs
    shape = (GRID, GRID) if belief == "grid" else (N_LEGAL_PAIRS,)
    return spaces.Dict({"obs": obs, "belief": spaces.Box(0.0, 1.0, shape, np.float32)})


def check_belief_layout(belief: object) -> str | None:
    if belief not in BELIEF_LAYOUTS:
        raise ValueError(f'belief must be None, "grid" or "compact", not {belief!r}')
    return belief  # type: ignore[return-value]


def action_index(action: Any, n_actions: int = 4, domain: str = "the Finger domain") -> int:
    """An action as a Python int in ``0..n_actions``; refuses floats, bools, strings and arrays
    of more than one value. ``domain`` names what has the actions, for the message."""
    if isinstance(action, (bool, np.bool_)):
        raise InvalidActionError(
            f"action {action!r} is a bool, not an action index 0..{n_actions}", action=action
        )
    try:
        a = operator.index(action)
    except TypeError:
        raise InvalidActionError(
            f"action {action!r} is not an integer: {domain} has actions 0..{n_actions}", action=action
        ) from None
    if not 0 <= a < n_actions:
        raise InvalidActionError(f"action {a} is out of range: {domain} has actions 0..{n_actions}", action=a)
    return a


def episode_seed(env: gym.Env, seed: int | None) -> int | None:
    """The seed a single environment's ``reset(seed=seed)`` passes to Rust, Gymnasium's rule:
    a given seed as an int; ``None`` continues the environment's stream, or, on the first
    reset of an environment never seeded, draws one from fresh entropy (``env.np_random``,
    which ``gym.Env.reset`` has just set up). Marks ``env`` as seeded (its ``_seeded`` flag)."""
    if seed is None and not env._seeded:  # type: ignore[attr-defined]
        seed = int(env.np_random.integers(0, 2**63))
    if seed is not None:
        seed = operator.index(seed)
        env._seeded = True  # type: ignore[attr-defined]
    return seed


class FingerPOMDPEnv(gym.Env):
    """The Finger POMDP of Nguyen et al. (2020), stepped by the Rust simulator.

    Observation: ``(θ, x_c)`` as ``MultiDiscrete([3, 41])`` (θ: 0 negative, 1 zero, 2
    positive; x_c the cart cell). With ``belief="grid"`` or ``"compact"`` the observation is a
    ``Dict`` with ``"obs"`` and ``"belief"``: the exact Bayes-filter belief over the hidden
    bump pair, as a 41 × 41 grid indexed ``[x_l, x_r]`` or as 494 values over the legal pairs
    (``finger_pomdp.LEGAL_PAIRS`` order). Actions: 0 left-soft, 1 left-hard, 2 right-soft, 3
    right-hard. Reward 1 when the right bump is pushed right. ``terminated``: a bump moved;
    ``truncated``: 100 steps without a push. ``info`` holds the privileged ``x_l`` and ``x_r``.

    ``reset(seed=s)`` gives exactly the episode that ``finger_sim::FingerEnv::reset(Some(s))``
    gives in Rust; ``reset(options={"state": (θ, x_c, x_l, x_r)})`` starts from a given legal
    start state. Stepping a finished episode raises ``EpisodeOverError``; an action outside
    ``0..4`` raises ``InvalidActionError``.

    Every array returned is new: the Rust core writes each step's observation and belief
    straight into freshly allocated NumPy arrays, without an intermediate copy.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        belief: str | None = None,
        render_mode: str | None = None,
        render_belief: bool | None = None,
    ) -> None:
        self.belief_layout = check_belief_layout(belief)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        self.render_mode = render_mode
        # The heatmap is drawn by default when the belief is tracked.
        self.render_belief = (belief is not None) if render_belief is None else bool(render_belief)
        layout = "none" if belief is None else belief
        # A belief is tracked for rendering even when it is not observed.
        if belief is None and self.render_belief:
            layout = "compact"
        self._batch = _native.FingerBatch(1, layout, False)
        self._belief_shape: tuple[int, ...] | None = (
            None if belief is None else ((1, GRID, GRID) if belief == "grid" else (1, N_LEGAL_PAIRS))
        )
        self._native_belief_shape = (1, self._batch.belief_dim) if self._batch.belief_dim else None
        self._step_belief_shape = None if self._native_belief_shape is None else (
            self._belief_shape[1:] if self._belief_shape is not None else self._native_belief_shape[1:]
        )
        self.observation_space = observation_spaces(belief)
        self.action_space = spaces.Discrete(4)
        self._reward = np.zeros(1, np.float64)
        self._terminated = np.zeros(1, np.bool_)
        self._truncated = np.zeros(1, np.bool_)
        self._bumps = np.zeros((1, 2), np.int64)
        self._seeded = False

    def _outputs(self) -> tuple[np.ndarray, np.ndarray | None]:
        obs = np.empty((1, 2), np.int64)
        if self._belief_shape is not None:
            belief = np.empty(self._belief_shape, np.float32)
        elif self._native_belief_shape is not None:
            belief = np.empty(self._native_belief_shape, np.float32)
        else:
            belief = None
        return obs, belief

    def _observation(self, obs: np.ndarray, belief: np.ndarray | None) -> Any:
        if self.belief_layout is None:
            return obs[0]
        return {"obs": obs[0], "belief": belief[0]}  # type: ignore[index]

    def _info(self) -> dict[str, Any]:
        return {"x_l": int(self._bumps[0, 0]), "x_r": int(self._bumps[0, 1])}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        state = None
        if options is not None:
            unknown = set(options) - {"state"}
            if unknown:
                raise ValueError(f"unknown reset options {sorted(unknown)}; the only one is 'state'")
            if "state" in options:
                state = tuple(int(v) for v in options["state"])
                if len(state) != 4:
                    raise ShapeError(f"options['state'] must be (θ, x_c, x_l, x_r), not {options['state']!r}")
        seed = episode_seed(self, seed)
        obs, belief = self._outputs()
        outputs = (obs, belief, self._reward, self._terminated, self._truncated, self._bumps)
        if state is None or seed is not None:
            # A seed given with a state still reseeds the stream of the later episodes.
            self._batch.reset(0, seed, None, *outputs)
        if state is not None:
            self._batch.reset(0, None, state, *outputs)
        return self._observation(obs, belief), self._info()

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        a = action_index(action)
        obs = np.empty(2, np.int64)
        belief = np.empty(self._step_belief_shape, np.float32) if self._step_belief_shape else None
        reward, terminated, truncated, x_l, x_r = self._batch.step_one(a, obs, belief)
        info = {"x_l": x_l, "x_r": x_r}
        if self.belief_layout is None:
            return obs, reward, terminated, truncated, info
        return {"obs": obs, "belief": belief}, reward, terminated, truncated, info

    # Privileged and diagnostic accessors (not part of the Gymnasium API).

    def state(self) -> tuple[int, int, int, int]:
        """The true state ``(θ, x_c, x_l, x_r)``."""
        return self._batch.state(0)

    def belief_grid(self) -> np.ndarray | None:
        """The exact belief as a new 41 × 41 ``float64`` array (``None`` when none is tracked)."""
        return self._batch.belief_grid(0)

    @property
    def elapsed_steps(self) -> int:
        """Steps taken in the current episode."""
        return self._batch.steps(0)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() was called without render_mode='rgb_array'")
            return None
        from .render import draw

        grid = self._batch.belief_grid(0) if self.render_belief else None
        return draw(self._batch.state(0), grid)

