"""Deprecated: moved to :mod:`formation_env.integrations.sb3`.

Importing this module warns (``DeprecationWarning``) and gives that module itself, so
``formation_env.sb3.X is formation_env.integrations.sb3.X``.
"""

from __future__ import annotations

import sys
import warnings

from formation_env.integrations import sb3 as _moved

warnings.warn(
    "formation_env.sb3 moved to formation_env.integrations.sb3; import it from there",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
