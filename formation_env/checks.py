"""Field checks shared by the frozen config dataclasses (:mod:`formation_env.config`,
:mod:`formation_env.robot`): each raises ``ValueError`` naming ``Class.field``, what is
allowed and what was given."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["MAX_COUNT", "MAX_VALUE", "count", "finite", "flag", "positive"]

#: Largest number a config takes (lengths [m], speeds, stds, weights, dt [s]).
MAX_VALUE = 1e5
#: Largest count a config takes (steps, tries).
MAX_COUNT = 2**62


def finite(value: object) -> bool:
    """True for a real int or float (not a bool) that is finite as a float."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int beyond float range
        return False


def positive(obj: object, *names: str, allow_zero: bool = False) -> None:
    """Each field a finite number > 0 (>= 0 with ``allow_zero``) and <= :data:`MAX_VALUE`;
    a float -0.0 becomes 0.0."""
    for name in names:
        value = getattr(obj, name)
        ok = finite(value) and (value >= 0 if allow_zero else value > 0)
        if not ok:
            rel = ">= 0" if allow_zero else "> 0"
            raise ValueError(
                f"{type(obj).__name__}.{name} must be a finite number {rel}, got {value!r}"
            )
        if value > MAX_VALUE:
            raise ValueError(f"{type(obj).__name__}.{name} must be <= {MAX_VALUE:g}, got {value!r}")
        if value == 0 and isinstance(value, float):
            object.__setattr__(obj, name, 0.0)  # -0.0 -> 0.0 (numpy rejects a scale of -0.0)


def count(obj: object, name: str, minimum: int, maximum: int = MAX_COUNT) -> None:
    """The field an int (not a bool) in [minimum, maximum]."""
    value = getattr(obj, name)
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise ValueError(f"{type(obj).__name__}.{name} must be an int >= {minimum}, got {value!r}")
    if value > maximum:
        raise ValueError(f"{type(obj).__name__}.{name} must be <= {maximum}, got {value!r}")


def flag(obj: object, name: str, *also: type) -> None:
    """A bool field (``numpy.bool_`` becomes ``bool``); ``also``: other accepted types."""
    value = getattr(obj, name)
    if isinstance(value, np.bool_):
        object.__setattr__(obj, name, bool(value))
    elif not isinstance(value, (bool, *also)):
        alt = "".join(f" or a {cls.__name__}" for cls in also)
        raise ValueError(f"{type(obj).__name__}.{name} must be a bool{alt}, got {value!r}")
