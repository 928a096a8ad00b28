"""The error a configuration that cannot be built raises; its own module so that every
other module of the package (the config, the interfaces) can import it without a cycle."""

from __future__ import annotations

from datamodules.errors import UserError


class ConfigError(UserError, ValueError):
    """A configuration that cannot be built; the message names the setting and the fix."""
