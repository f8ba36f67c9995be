"""Errors that the command line reports in one or two lines with exit status 2.

They are defined in ``plant.errors`` (every layer raises them); this module names them for
the application."""

from __future__ import annotations

from plant.errors import ConfigError, UsageError, UserError

USER_ERRORS = (UserError,)

__all__ = ["ConfigError", "USER_ERRORS", "UsageError", "UserError"]
