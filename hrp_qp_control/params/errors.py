"""Errors of the configuration files, and the one way every config file is read."""

from __future__ import annotations

from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A configuration problem, with a message naming the offending key or file."""


def load_yaml(path: str | Path, what: str = "config file") -> dict:
    """A YAML file's top-level mapping; a missing file, a syntax error or a non-mapping is one
    ConfigError line naming the file (and the line and column of a syntax error)."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{what} not found: {p}") from None
    except OSError as e:
        raise ConfigError(f"{what} {p}: cannot read it ({e.strerror})") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise ConfigError(f"{what} {p}: YAML syntax error{at}: {problem}") from None
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{what} {p}: the file must be a mapping of keys (got {type(raw).__name__})")
    return raw
