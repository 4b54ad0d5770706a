"""Child process that reads Cyclone's builtin discovery topics and prints them as JSON lines.

Reading DCPSPublication/DCPSSubscription from Python can crash cyclonedds 11.0.1, so no node
process does it: `discover()` runs this module in its own process and keeps whatever it printed
(each line is flushed as soon as it is read) even if the process dies.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time


def _probe(duration: float):
    from cyclonedds.builtin import (
        BuiltinDataReader,
        BuiltinTopicDcpsParticipant,
        BuiltinTopicDcpsPublication,
        BuiltinTopicDcpsSubscription,
    )
    from cyclonedds.core import InstanceState, Policy, ReadCondition, SampleState, ViewState, WaitSet
    from cyclonedds.util import duration as dds_duration

    from .dds_backend import create_participant
    from ..launch_support import domain_id

    _domain, participant = create_participant(domain_id())  # the domain kept alive with the participant
    waitset = WaitSet(participant)
    readers = {}
    for kind, topic in (
        ("pub", BuiltinTopicDcpsPublication),
        ("sub", BuiltinTopicDcpsSubscription),
        ("participant", BuiltinTopicDcpsParticipant),
    ):
        reader = BuiltinDataReader(participant, topic)
        cond = ReadCondition(reader, SampleState.NotRead | ViewState.Any | InstanceState.Alive)
        waitset.attach(cond)
        readers[kind] = (reader, cond)

    def user_data(qos):
        ud = qos[Policy.Userdata] if qos is not None else None
        return bytes(ud.data).decode("utf-8", "replace") if ud else ""

    def xcdr1_only(qos):
        rep = qos[Policy.DataRepresentation] if qos is not None else None
        return bool(rep and rep.use_cdrv0_representation and not rep.use_xcdrv2_representation)

    own = participant.guid
    deadline = time.monotonic() + duration
    while (left := deadline - time.monotonic()) > 0:
        waitset.wait(dds_duration(seconds=left))
        for kind, (reader, cond) in readers.items():
            for s in reader.take(64, condition=cond):
                if kind == "participant":
                    if s.key != own:
                        row = {"kind": kind, "key": s.key.hex, "user_data": user_data(s.qos)}
                        print(json.dumps(row), flush=True)
                    continue
                if s.participant_key == own:
                    continue
                row = {
                    "kind": kind,
                    "topic": s.topic_name,
                    "type": s.type_name,
                    "user_data": user_data(s.qos),
                    "participant": s.participant_key.hex,
                    "reliable": Policy.Reliability.BestEffort not in (s.qos or ()),
                    "transient_local": Policy.Durability.TransientLocal in (s.qos or ()),
                    "xcdr1_only": xcdr1_only(s.qos),
                }
                print(json.dumps(row), flush=True)


def discover(duration: float = 1.0, env: dict | None = None) -> list[dict]:
    """Endpoints and participants seen on the domain within `duration` seconds (probe child process)."""
    proc = subprocess.run(
        [sys.executable, "-m", __name__, "--duration", str(duration)],
        env=dict(os.environ if env is None else env),
        capture_output=True,
        text=True,
        timeout=duration + 30,
    )
    rows = []
    for line in proc.stdout.splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break  # a line cut by a crash
    return rows


def ros_topics(rows: list[dict]) -> dict[str, set[str]]:
    """ROS topic name -> ROS type names, from discovered `rt/...` endpoints."""
    from .dds_messages import ros_type_name

    topics: dict[str, set[str]] = {}
    for row in rows:
        if row.get("topic", "").startswith("rt/"):
            try:
                type_name = ros_type_name(row["type"])
            except ValueError:
                type_name = row["type"]
            topics.setdefault(row["topic"][2:], set()).add(type_name)
    return topics


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0)
    _probe(parser.parse_args(argv).duration)
    return 0


if __name__ == "__main__":
    sys.exit(main())
