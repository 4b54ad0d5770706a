"""`hrpqp topic list|echo`: inspect topics without ROS, like `ros2 topic`."""

from __future__ import annotations

import sys


def add_arguments(parser):
    sub = parser.add_subparsers(dest="topic_command", metavar="{list,echo}", required=True)
    lst = sub.add_parser("list", help="topics currently published or subscribed on the domain")
    lst.add_argument("-t", "--show-types", action="store_true", help="also print each topic's type")
    lst.add_argument("--wait", type=float, default=1.0, help="seconds of discovery to listen to (default 1)")
    echo = sub.add_parser("echo", help="print the messages of a topic as YAML")
    echo.add_argument("topic", help="topic name, e.g. /joint_states")
    echo.add_argument(
        "--type",
        dest="msg_type",
        help="message type, pkg/msg/Type or pkg/Type (e.g. "
        "sensor_msgs/msg/JointState, rosgraph_msgs/Clock); found from discovery when omitted",
    )
    echo.add_argument("--once", action="store_true", help="print one message and exit")
    echo.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        help="seconds to wait for a publisher when discovering the type (default 10)",
    )


def run(args) -> int:
    if args.topic_command == "list":
        return _list(args)
    return _echo(args)


def _discover(wait: float) -> dict[str, set[str]]:
    from hrp_qp_control.ros.middleware.graph_probe import discover, ros_topics

    return ros_topics(discover(wait))


def _list(args) -> int:
    for name, types in sorted(_discover(args.wait).items()):
        print(f"{name} [{', '.join(sorted(types))}]" if args.show_types else name)
    return 0


def _publisher_qos(topic: str, timeout: float):
    """(type, reliable, transient_local) of the publishers of `topic`, waiting up to `timeout` s."""
    import time

    from hrp_qp_control.ros.middleware.dds_messages import ros_type_name
    from hrp_qp_control.ros.middleware.graph_probe import discover

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pubs = [
            r
            for r in discover(min(1.0, max(0.2, deadline - time.monotonic())))
            if r["kind"] == "pub" and r["topic"] == "rt" + topic
        ]
        if pubs:
            return (
                ros_type_name(pubs[0]["type"]),
                all(p["reliable"] for p in pubs),
                all(p["transient_local"] for p in pubs),
            )
    return None


def _message_class(ros, name: str):
    """The message class of `pkg/msg/Type`, also spelt `pkg/Type` as ros2 does; None if unknown."""
    get = ros.msgs.get  # outside the try: a backend that cannot load is not an unknown type
    pkg, sep, rest = name.partition("/")
    try:
        return get(f"{pkg}/msg/{rest}" if sep and "/" not in rest else name)
    except (KeyError, ValueError, ImportError, AttributeError):  # how the DDS typestore and rclpy say "unknown"
        return None


def _unknown_type(name: str) -> int:
    print(
        f"hrpqp topic echo: unknown message type {name!r} (pkg/msg/Type or pkg/Type, e.g. sensor_msgs/msg/JointState)",
        file=sys.stderr,
    )
    return 2


def _echo(args) -> int:
    import yaml

    from hrp_qp_control import ros
    from hrp_qp_control.ros.conversions import message_to_dict

    topic = args.topic if args.topic.startswith("/") else "/" + args.topic
    msg_class, reliable, latched = None, False, False
    if args.msg_type:
        msg_class = _message_class(ros, args.msg_type)
        if msg_class is None:
            return _unknown_type(args.msg_type)
    found = _publisher_qos(topic, args.timeout if msg_class is None else 1.0)
    if found:
        reliable, latched = found[1], found[2]
    if msg_class is None:
        if not found:
            print(
                f"could not determine the type of {topic}: no publisher seen in {args.timeout} s; pass --type",
                file=sys.stderr,
            )
            return 1
        msg_class = _message_class(ros, found[0])
        if msg_class is None:
            return _unknown_type(found[0])
    # a best-effort reader matches every writer; reliable/transient-local only when all writers offer it
    qos = ros.qos_of(ros.QosSpec(reliable=reliable, depth=10, transient_local=latched))
    ros.init(["hrpqp", "--ros-args", "-r", "__node:=hrpqp_topic_echo"])
    try:
        node = ros.Node("hrpqp_topic_echo")
        printed: list[bool] = []

        def show(msg):
            if args.once and printed:
                return
            sys.stdout.write(
                yaml.safe_dump(message_to_dict(msg), sort_keys=False, default_flow_style=False, allow_unicode=True)
                + "---\n"
            )
            sys.stdout.flush()
            printed.append(True)

        node.create_subscription(msg_class, topic, show, qos)
        if args.once:
            ros.spin_until(node, lambda: bool(printed), float("inf"))
        else:
            ros.spin(node)
    finally:
        ros.shutdown()
    return 0
