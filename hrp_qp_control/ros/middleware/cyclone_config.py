"""The Cyclone DDS configuration of the DDS backend's participant, merged with the user's own.

rmw_cyclonedds_cpp (Jazzy, `check_create_domain`) prepends a config to `CYCLONEDDS_URI` per
ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET (also when unset) and LOCALHOST probe participant indices up
to 32 and add ROS_STATIC_PEERS; LOCALHOST also turns multicast off and adds localhost as a peer;
OFF hides the participant behind a per-process tag. We build the same, plus, for LOCALHOST, the
loopback interface: rmw_cyclonedds (Cyclone 0.10) sends its unicast announcements to 127.0.0.1, so
they arrive on `lo`, and Cyclone 11 drops discovery packets arriving on an interface it does not
use (it would pick eth0 by default): without `lo`, ROS 2 processes started after ours never
discover us.

Cyclone merges the fragments of a config list in order and accumulates the interfaces they name,
so an interface named twice is an error ("the same interface may not be selected twice"): `lo` is
added only when the user's configuration does not already select the loopback interface. Every
other choice of the user (their interfaces, peers, tracing, ...) is kept, after ours, so that it
wins where Cyclone keeps one value.

No cyclonedds import here: launchers and tests use it before any middleware exists.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path

LOOPBACK_INTERFACE = '<Interfaces><NetworkInterface name="lo"/></Interfaces>'

_INTERFACE = re.compile(r"<NetworkInterface\b([^>]*)>", re.IGNORECASE)
_ATTRIBUTE = re.compile(r"""\b(name|address)\s*=\s*["']([^"']*)["']""", re.IGNORECASE)
_LEGACY_ADDRESS = re.compile(r"<NetworkInterfaceAddress>\s*([^<\s]+)\s*<", re.IGNORECASE)
_ENV = re.compile(r"\$\{([^}:]+)(?::-([^}]*))?\}")


class UserConfigError(ValueError):
    """A `CYCLONEDDS_URI` entry that names a file which cannot be read."""


def discovery_range(env: Mapping[str, str]) -> str:
    """The discovery range rcl uses: OFF, LOCALHOST, SUBNET or SYSTEM_DEFAULT."""
    if env.get("ROS_LOCALHOST_ONLY") == "1":  # deprecated, and rcl still honours it first
        return "LOCALHOST"
    value = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip().upper()
    if value in ("OFF", "LOCALHOST", "SUBNET", "SYSTEM_DEFAULT"):
        return value
    return "SUBNET" if not value else "LOCALHOST"


def _expand(text: str, env: Mapping[str, str]) -> str:
    """Cyclone's `${NAME}` and `${NAME:-default}` expansion, from `env`."""
    return _ENV.sub(lambda m: env.get(m.group(1)) or (m.group(2) or ""), text)


def user_fragments(uri: str, env: Mapping[str, str]) -> list[str]:
    """The XML of each entry of a `CYCLONEDDS_URI` list (inline, or a file read), with the `${NAME}`s
    Cyclone expands in a config's text."""
    fragments = []
    for entry in (e.strip() for e in uri.split(",")):
        if not entry:
            continue
        if entry.startswith("<"):
            fragments.append(_expand(entry, env))
            continue
        path = Path(os.path.expanduser(entry[len("file://") :] if entry.startswith("file://") else entry))
        try:
            fragments.append(_expand(path.read_text(), env))
        except OSError as e:
            raise UserConfigError(f"CYCLONEDDS_URI names {entry!r}, which cannot be read ({e.strerror})") from e
    return fragments


def named_interfaces(fragments: list[str]) -> list[str]:
    """The interfaces (names or addresses) the fragments select, in their order."""
    found = []
    for xml in fragments:
        for attributes in _INTERFACE.findall(xml):
            found += [value for _, value in _ATTRIBUTE.findall(attributes)]
        found += _LEGACY_ADDRESS.findall(xml)
    return found


def is_loopback(interface: str) -> bool:
    return interface == "lo" or interface.startswith("lo:") or interface.startswith("127.") or interface == "::1"


def participant_config(env: Mapping[str, str] | None = None) -> str | None:
    """The config string for the participant (ours, then the user's `CYCLONEDDS_URI`), or None for
    Cyclone's defaults. UserConfigError when a file the user names cannot be read."""
    if env is None:
        env = os.environ
    base = env.get("CYCLONEDDS_URI", "")
    kind = discovery_range(env)
    if kind == "SYSTEM_DEFAULT":
        return base or None
    peers = [p for p in env.get("ROS_STATIC_PEERS", "").split(";") if p.strip()] if kind != "OFF" else []
    general, discovery = (
        "",
        "<ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>",
    )
    if kind == "LOCALHOST":
        has_loopback = any(is_loopback(i) for i in named_interfaces(user_fragments(base, env)))
        general = ("" if has_loopback else LOOPBACK_INTERFACE) + "<AllowMulticast>false</AllowMulticast>"
        peers = ["localhost", *peers]
    elif kind == "OFF":
        general = "<AllowMulticast>false</AllowMulticast>"
        discovery = f"<ParticipantIndex>none</ParticipantIndex><Tag>ros_discovery_off_{os.getpid()}</Tag>"
    if peers:
        discovery += "<Peers>" + "".join(f'<Peer address="{p.strip()}"/>' for p in peers) + "</Peers>"
    general = f"<General>{general}</General>" if general else ""
    ours = f"<CycloneDDS><Domain>{general}<Discovery>{discovery}</Discovery></Domain></CycloneDDS>"
    return ours + ("," + base if base else "")
