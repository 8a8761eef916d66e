"""The Finger POMDP of "Imitation Learning in POMDPs with Contacts" (Nguyen, Song, Amato, Platt,
2020) and its exact Bayes-filter belief, stepped in Rust.

Importing the package registers ``"FingerPOMDP-v0"`` with Gymnasium::

    import gymnasium as gym
    import finger_pomdp

    env = gym.make("FingerPOMDP-v0", belief="compact")
    vec = gym.make_vec("FingerPOMDP-v0", num_envs=1024, vectorization_mode="vector_entry_point")

Entry points: ``FingerPOMDPEnv``, ``FingerPOMDPVectorEnv``, ``BeliefFilter`` (the Finger filter
on its own), ``TabularPomdp`` and ``TabularFilter`` (any discrete POMDP, e.g. from a
``.pomdp`` file), ``PomdpFileEnv`` and ``PomdpFileVectorEnv`` (any ``.pomdp`` file as an
environment, ``"PomdpFile-v0"``), the exceptions in ``finger_pomdp.errors``.
"""

from __future__ import annotations

from importlib import metadata as _metadata

import gymnasium as gym

from . import errors
from ._native import BeliefFilter, TabularFilter, TabularPomdp
from .env import GRID, HORIZON, LEGAL_PAIRS, N_LEGAL_PAIRS, FingerPOMDPEnv
from .errors import *  # noqa: F401,F403
from .pomdp_file import PomdpFileEnv, PomdpFileVectorEnv
from .vector import FingerPOMDPVectorEnv

try:
    __version__ = _metadata.version("finger-pomdp")
except _metadata.PackageNotFoundError:  # a source tree on sys.path, not installed
    __version__ = "0.0.0+unknown"

ENV_ID = "FingerPOMDP-v0"

if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="finger_pomdp.env:FingerPOMDPEnv",
        vector_entry_point="finger_pomdp.vector:FingerPOMDPVectorEnv",
    )

FILE_ENV_ID = "PomdpFile-v0"

if FILE_ENV_ID not in gym.registry:
    gym.register(
        id=FILE_ENV_ID,
        entry_point="finger_pomdp.pomdp_file:PomdpFileEnv",
        vector_entry_point="finger_pomdp.pomdp_file:PomdpFileVectorEnv",
    )

ACTIONS = ("left-soft", "left-hard", "right-soft", "right-hard")

__all__ = [
    "ACTIONS",
    "ENV_ID",
    "FILE_ENV_ID",
    "GRID",
    "HORIZON",
    "LEGAL_PAIRS",
    "N_LEGAL_PAIRS",
    "BeliefFilter",
    "FingerPOMDPEnv",
    "FingerPOMDPVectorEnv",
    "PomdpFileEnv",
    "PomdpFileVectorEnv",
    "TabularFilter",
    "TabularPomdp",
    "errors",
    *errors.__all__,
]
