"""Errors that the command line reports in one or two lines with exit status 2."""

from __future__ import annotations

from app.config import ConfigError


class UsageError(Exception):
    """Bad input from the user (a file, a value, a missing device), already worded."""


USER_ERRORS = (ConfigError, UsageError)
