"""The error a configuration that cannot be built raises; its own module so that every
other module of the package (the config, the interfaces) can import it without a cycle.
The class lives in :mod:`datamodules.errors`, so that the data configuration raises the
same one."""

from __future__ import annotations

from datamodules.errors import ConfigError

__all__ = ["ConfigError"]
