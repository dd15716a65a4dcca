"""Errors that reach users: each names the parameter, the value and what is allowed."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np


class SpringmeshError(Exception):
    """Base class for every error springmesh raises on purpose."""


class ParameterError(SpringmeshError, ValueError):
    """An input value outside what is allowed."""

    def __init__(self, name: str, value: Any, allowed: str) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        # One line, always: a name the user typed (a study's key) may hold a newline.
        super().__init__(f"invalid {_one_line(name)}={value!r}: {_one_line(allowed)}")


def _one_line(text: Any) -> str:
    text = str(text)
    return text if text.isprintable() else text.encode("unicode_escape").decode("ascii")


class SimulationError(SpringmeshError, RuntimeError):
    """The simulation went numerically wrong (NaN, exploding speeds)."""


def check_positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    """Return ``value`` as float if finite and > 0 (or >= 0), else raise ParameterError.
    Only real numbers are numbers here: not text ("2"), booleans or complex numbers."""
    v = check_real(name, value)
    ok = v >= 0 if allow_zero else v > 0
    if not (v == v and abs(v) != float("inf") and ok):  # v == v rejects NaN
        raise ParameterError(
            name, value, "must be a finite number " + (">= 0" if allow_zero else "> 0")
        )
    return v


def check_real(name: str, value: Any) -> float:
    """``value`` as float if it is a finite real number (not text, a boolean or complex)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(name, value, "must be a number")
    try:
        v = float(value)
    except (OverflowError, ValueError):
        raise ParameterError(name, value, "must be a finite number") from None
    if not (v == v and abs(v) != float("inf")):
        raise ParameterError(name, value, "must be a finite number")
    return v


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ParameterError(name, value, "must be one of " + ", ".join(map(repr, choices)))
    return value


def check_int(name: str, value: Any, minimum: int) -> int:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int,))
        and not (hasattr(value, "__index__"))
    ):
        raise ParameterError(name, value, f"must be an integer >= {minimum}")
    v = int(value)
    if v < minimum:
        raise ParameterError(name, value, f"must be an integer >= {minimum}")
    return v


def check_bool(name: str, value: Any) -> bool:
    """A switch: True or False (numpy's bool too), never a number or a string."""
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterError(name, value, "must be true or false")
    return bool(value)


def check_index(name: str, index: Any, n: int) -> int:
    """An integer index in 0..n-1 (a node, a link, an object)."""
    ok = not isinstance(index, bool) and hasattr(index, "__index__") and 0 <= index < n
    if not ok:
        raise ParameterError(name, index, f"must be an index in 0..{n - 1}")
    return int(index)


class EngineUnavailableError(SpringmeshError):
    """An engine whose package is not installed."""


class UnsupportedSceneError(SpringmeshError):
    """A scene that an engine cannot realise; raised before anything is built."""
