"""The user's CYCLONEDDS_URI merged with the DDS backend's own configuration, never doubled.

Cyclone accumulates the interfaces that the fragments of a config list name, so `lo` named by the
user and by us is an error at participant creation. Each case is built into a real participant;
a participant that cannot be created is one line naming Cyclone's reason (exit 2 from a node)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from hrp_qp_control.ros.middleware.cyclone_config import named_interfaces, participant_config, user_fragments
from hrp_qp_control.ros.launch_support import MODULES, child_env, unique_domain_id

LO = '<CycloneDDS><Domain><General><Interfaces><NetworkInterface name="lo"/></Interfaces></General></Domain></CycloneDDS>'
LOCALHOST = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def loopbacks(config: str, env: dict) -> int:
    """How many times the whole config list (ours and the user's files) selects the loopback interface."""
    return sum(i in ("lo", "127.0.0.1") for i in named_interfaces(user_fragments(config, env)))


def users_cases(tmp_path) -> dict[str, tuple[str, int]]:
    """name -> (CYCLONEDDS_URI, how many interfaces the merged config must name)."""
    listed = LO.replace('<NetworkInterface name="lo"/>', '<NetworkInterface name="lo"/><NetworkInterface name="eth0"/>')
    path = tmp_path / "cyclone.xml"
    path.write_text(f'<?xml version="1.0" encoding="UTF-8"?>\n{LO}\n')
    peers = "<CycloneDDS><Domain><Discovery><Peers><Peer address='10.9.8.7'/></Peers></Discovery></Domain></CycloneDDS>"
    return {
        "lo named inline": (LO, 1),
        "an interface list with lo": (listed, 2),
        "lo by address": (LO.replace('name="lo"', 'address="127.0.0.1"'), 1),
        "a file URI": (f"file://{path}", 1),
        "a plain path": (str(path), 1),
        "lo through a variable": (LO.replace('"lo"', '"${HRP_TEST_IF}"'), 1),
        "eth0 only": (LO.replace('"lo"', '"eth0"'), 2),  # lo added beside the user's interface
        "inline XML without interfaces": (peers, 1),
    }


def test_each_interface_is_selected_once(tmp_path):
    for name, (uri, count) in users_cases(tmp_path).items():
        env = dict(LOCALHOST, CYCLONEDDS_URI=uri, HRP_TEST_IF="lo")
        config = participant_config(env)
        assert loopbacks(config, env) == 1, name
        assert len(named_interfaces(user_fragments(config, env))) == count, name
        assert config.endswith("," + uri), f"{name}: the user's config comes after ours, whole"
        assert '<Peer address="localhost"/>' in config and "<AllowMulticast>false" in config, name


def test_the_users_peers_and_the_ranges_rules_are_kept(tmp_path):
    env = dict(LOCALHOST, ROS_STATIC_PEERS="10.1.2.3", CYCLONEDDS_URI=LO)
    config = participant_config(env)
    assert '<Peer address="localhost"/><Peer address="10.1.2.3"/>' in config
    subnet = participant_config({"CYCLONEDDS_URI": LO})  # SUBNET adds no interface, so nothing can double
    assert "<Interfaces>" not in subnet.split(",", 1)[0] and subnet.endswith("," + LO)


@pytest.mark.integration
def test_the_merged_configs_make_participants(tmp_path, monkeypatch):
    """Cyclone itself accepts each merged list (a doubled `lo` would raise here)."""
    from hrp_qp_control.ros.middleware.dds_backend import create_participant

    for name, (uri, _) in users_cases(tmp_path).items():
        if "eth0" in uri:
            continue  # no eth0 on every machine
        monkeypatch.setenv("CYCLONEDDS_URI", uri)
        monkeypatch.setenv("HRP_TEST_IF", "lo")
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        domain, participant = create_participant(unique_domain_id())
        assert participant.guid is not None, name
        del domain, participant


@pytest.mark.integration
@pytest.mark.parametrize(
    "uri, cause",
    [
        (LO.replace('"lo"', '"nosuch0"'), "nosuch0: does not match an available interface"),
        ("<NoSuchElement/>", "NoSuchElement: unknown element"),
        ("file:///no/such/cyclone.xml", "'file:///no/such/cyclone.xml', which cannot be read"),
    ],
)
def test_a_participant_that_cannot_be_made_is_one_line_and_exit_2(uri, cause):
    env = child_env(CYCLONEDDS_URI=uri, HRP_ROS_BACKEND="dds")
    done = subprocess.run(
        [sys.executable, "-m", MODULES["controller"]], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2 and done.stdout == "", done.stderr
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.startswith("[FATAL] [controller]: configuration: cannot create the DDS participant"), done.stderr
    assert cause in done.stderr, done.stderr
