"""The exceptions of ``finger_pomdp``.

Every error of the Rust core is raised as one of these, with the fields of the Rust error as
attributes (``err.step``, ``err.index``, ``err.action`` ...). Each class also derives from the
built-in exception a Python user would expect (``ValueError`` for bad input, ``RuntimeError``
for a call made in the wrong state), so ``except ValueError`` works too.
"""

from __future__ import annotations


class FingerPomdpError(Exception):
    """Base class of every error raised by ``finger_pomdp``."""

    def __init__(self, message: str, **attrs: object) -> None:
        super().__init__(message)
        for key, value in attrs.items():
            setattr(self, key, value)


class InvalidActionError(FingerPomdpError, ValueError):
    """An action outside ``0..4`` (attributes: ``action``, and ``index`` in a vector env)."""


class EpisodeOverError(FingerPomdpError, RuntimeError):
    """``step`` on an episode that has ended, or before the first ``reset`` (``steps``)."""


class InvalidStartError(FingerPomdpError, ValueError):
    """``reset(options={"state": ...})`` with a state that is not a legal start state."""


class InvalidObservationError(FingerPomdpError, ValueError):
    """An observation that is not ``(θ in 0..3, x_c in 0..=40)`` (``obs``)."""


class ShapeError(FingerPomdpError, ValueError):
    """An array or argument list of the wrong length, dtype layout or shape."""


class BeliefError(FingerPomdpError, ValueError):
    """The Finger belief filter refused an update (``step``)."""


class ImpossibleObservationError(BeliefError):
    """No hypothesis of the belief explains the observation; the belief is unchanged.

    Attributes: ``step`` (1 for the first update after a reset), ``prev``, ``action``, ``obs``,
    ``terminated``.
    """


class BeliefEpisodeEndedError(BeliefError):
    """An update after the terminal step (``step``, ``ended_at``): reset the filter first."""


class InvalidPriorError(BeliefError):
    """A prior the filter cannot hold (wrong shape, negative, not finite, no mass...)."""


class TabularError(FingerPomdpError, ValueError):
    """The tabular model or filter refused its input."""


class TabularImpossibleObservationError(TabularError):
    """The observation has probability 0 under the belief (``step``, ``action``, ``observation``)."""


class PomdpParseError(FingerPomdpError, ValueError):
    """A malformed ``.pomdp`` file (``line``, 1-based)."""


class PomdpModelError(FingerPomdpError, ValueError):
    """A ``.pomdp`` model an environment cannot play: too many states, a bad discount or horizon."""


__all__ = [
    "FingerPomdpError",
    "InvalidActionError",
    "EpisodeOverError",
    "InvalidStartError",
    "InvalidObservationError",
    "ShapeError",
    "BeliefError",
    "ImpossibleObservationError",
    "BeliefEpisodeEndedError",
    "InvalidPriorError",
    "TabularError",
    "TabularImpossibleObservationError",
    "PomdpParseError",
    "PomdpModelError",
]
