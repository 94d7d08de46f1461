"""Deprecated: moved to :mod:`formation_env.integrations.features`.

Importing this module warns (``DeprecationWarning``) and gives that module itself, so
``formation_env.features.X is formation_env.integrations.features.X``.
"""

from __future__ import annotations

import sys
import warnings

from formation_env.integrations import features as _moved

warnings.warn(
    "formation_env.features moved to formation_env.integrations.features; import it from there",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
