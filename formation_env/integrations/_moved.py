"""The old homes of the integration modules: each warns and stands for the new one."""

from __future__ import annotations

import importlib
import sys
import warnings

__all__ = ["alias"]


def alias(old: str, new: str) -> None:
    """Make the module ``old`` (being imported) the module ``new``, with a
    ``DeprecationWarning`` naming both."""
    warnings.warn(f"{old} moved to {new}; import it from there", DeprecationWarning, stacklevel=3)
    sys.modules[old] = importlib.import_module(new)
