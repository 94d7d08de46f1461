"""Runners that reproduce the thesis tables and compare policies."""
