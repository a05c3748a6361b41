"""Configuration as data: TOML files checked against small typed schemas.

Every package of the project (autopilot, plant, ground tools) describes its configuration
as a schema of :class:`Field` entries. :func:`parse` checks a loaded table against it and
fails with a :class:`ConfigError` that names the file and the dotted field, so a typo or an
out-of-range number is reported before anything flies. NaN and infinity are always refused.
``quav_config.outcomes`` holds what every side shares besides: the run outcomes and their monitor.
"""
from .schema import ConfigError, Field, load_toml, parse, merge, apply_overrides

__all__ = ["ConfigError", "Field", "load_toml", "parse", "merge", "apply_overrides"]
