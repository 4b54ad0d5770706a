"""Find the package's shared files (config, models, launch) wherever the package is installed.

Order: $HRP_QP_SHARE, the ROS package share directory (colcon install), a source checkout
(editable pip install), then <prefix>/share/hrp_qp_control (plain pip install).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE = "hrp_qp_control"


def _candidates():
    env = os.environ.get("HRP_QP_SHARE")
    if env:
        yield Path(env)
    try:
        from ament_index_python.packages import get_package_share_directory

        yield Path(get_package_share_directory(PACKAGE))
    except Exception:  # not a ROS install, or the package is not in the ament index
        pass
    yield Path(__file__).resolve().parents[2]  # the source checkout: hrp_qp_control/runtime/ in it
    yield Path(sys.prefix) / "share" / PACKAGE
    here = Path(__file__).resolve()
    # colcon install without ROS: <install>/hrp_qp_control/lib/pythonX/site-packages/hrp_qp_control
    for parent in here.parents:
        share = parent / "share" / PACKAGE
        if share.is_dir():
            yield share


def share_dir() -> Path:
    for c in _candidates():
        if (c / "config").is_dir() and (c / "models").is_dir():
            return c
    raise FileNotFoundError(f"cannot find the {PACKAGE} share directory (config/, models/); set HRP_QP_SHARE")


def resolve(path: str | os.PathLike) -> Path:
    """An absolute path as given; a relative one under the share directory if it is there, else
    relative to the working directory (so a user's own file still works)."""
    p = Path(path).expanduser()
    if p.is_absolute():
        return p
    packaged = share_dir() / p
    return packaged if packaged.exists() else p.resolve()


def _packaged(folder: str, name: str) -> Path:
    """A packaged file by name (never shadowed by a same-named folder in the working directory);
    an absolute path is taken as given."""
    p = Path(name).expanduser()
    return p if p.is_absolute() else share_dir() / folder / p


def config_path(name: str) -> Path:
    return _packaged("config", name)


def config_file(path: str | os.PathLike) -> Path:
    """A config file the user names: the path as given if it is absolute or exists from the working
    directory, else the packaged config file of that name."""
    p = Path(path)
    return p if p.is_absolute() or p.exists() else config_path(str(p))


def model_path(name: str = "hrp5p_like.xml") -> Path:
    return _packaged("models", name)


def packaged_robots() -> list[str]:
    return sorted(p.stem for p in (share_dir() / "config" / "robots").glob("*.yaml"))


def robot_file(robot: str | os.PathLike) -> Path:
    """A robot's file: a packaged robot by name (`talos`), else a path (absolute, from the working
    directory, or under the packaged config folder as in `robots/talos.yaml`)."""
    from hrp_qp_control.params.errors import ConfigError

    text = str(robot).strip()
    if not text:
        raise ConfigError(f"no robot given (a packaged robot: {', '.join(packaged_robots())}; or a robot file)")
    if "/" not in text and not text.endswith((".yaml", ".yml")):
        p = share_dir() / "config" / "robots" / f"{text}.yaml"
        if p.exists():
            return p
        raise ConfigError(
            f"robot '{text}' is not a packaged robot ({', '.join(packaged_robots())}) and not a robot file path"
        )
    p = config_file(Path(text).expanduser())
    if not p.exists():
        raise ConfigError(f"robot file not found: {text}")
    return p.resolve()
