"""Moved to :mod:`framework.api` (hook markers and specifications live beside the spec classes); a re-export."""

from framework.api import PROJECT, hookimpl, hookspec  # noqa: F401
