"""Edits of a parsed YAML file (nested dicts and lists) for the tests of what a loader refuses."""

from __future__ import annotations

DELETE = KeyError  # as the value: remove the key rather than set it


def set_at(raw, path, value):
    """Set `raw[path[0]][path[1]]...` to `value` (DELETE: remove it); `raw`, edited in place."""
    node = raw
    for k in path[:-1]:
        node = node[k]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return raw


def edit_at(path, value):
    """`set_at` of `path` and `value` as a function of the mapping, for a parametrize list."""
    return lambda raw: set_at(raw, path, value)
