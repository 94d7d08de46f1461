"""Deprecated: moved to :mod:`formation_env.integrations.supersuit`.

Importing this module warns (``DeprecationWarning``) and gives that module itself, so
``formation_env.supersuit.X is formation_env.integrations.supersuit.X``.
"""

from __future__ import annotations

import sys
import warnings

from formation_env.integrations import supersuit as _moved

warnings.warn(
    "formation_env.supersuit moved to formation_env.integrations.supersuit; import it from there",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
