"""The one error base of lrsim: bad input from the user, already worded.

It lives in the lowest package because every layer raises it (a config range in the plant,
a missing joystick in io_devices, a damaged run file in sessions); the command line prints
any ``UserError`` as one line with exit status 2 and never a traceback.
"""

from __future__ import annotations


class UserError(Exception):
    """Bad input from the user (a file, a value, a missing device), worded for them."""


class ConfigError(UserError):
    """A configuration problem: names the file, line, key and value at fault."""


class UsageError(UserError):
    """A bad option, file or device: names the option, file or device at fault."""
