"""Deprecated: moved to :mod:`formation_env.integrations.supersuit` (importing this warns and
gives that module itself)."""

from formation_env.integrations._moved import alias

alias(__name__, "formation_env.integrations.supersuit")
