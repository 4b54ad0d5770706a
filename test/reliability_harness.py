"""The nodes' objects in this process on the DDS backend (private ROS_DOMAIN_ID), for tests that
call their subscription callbacks directly, and a lockstep loop of the MuJoCo simulator core with
an in-process controller node fed through its own callbacks."""

from __future__ import annotations

import os

import numpy as np

from hrp_qp_control.ros.launch_support import unique_domain_id


class InProcess:
    def __init__(self, *ros_args: str):
        """`ros_args`: --ros-args items for every node, e.g. "-p", "use_sim_time:=true"."""
        self.env = {
            "ROS_DOMAIN_ID": str(unique_domain_id()),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "HRP_ROS_BACKEND": "dds",
        }
        self._saved = {k: os.environ.get(k) for k in self.env}
        os.environ.update(self.env)
        from hrp_qp_control import ros

        ros.init(["reliability_tests", *(("--ros-args",) + ros_args if ros_args else ())])
        self.ros = ros
        self.closed = False

    def close(self):
        """Idempotent: a module's fixtures may close the same harness twice."""
        if self.closed:
            return
        self.closed = True
        self.ros.shutdown()
        for k, v in self._saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v

    def _values(self, file_name, section, node_params, params):
        from hrp_qp_control.ros.startup import packaged_defaults

        values = packaged_defaults(file_name, section)
        values.update({k: p.default for k, p in node_params.items()})
        values.update(params)
        return values

    def controller(self, name="controller", **params):
        from hrp_qp_control.nodes import controller_node as m

        node = self.ros.create_node(name)
        ctrl = m.ControllerNode(self.ros, node, self._values(m.PARAMS_FILE, m.SECTION, m.NODE_PARAMS, params))
        ctrl.published = []  # (stamp, efforts) of every /joint_commands message, in order
        publish = ctrl.commands.publish

        def record(messages):
            jmsg = messages[0]
            ctrl.published.append(
                (jmsg.header.stamp.sec * 1_000_000_000 + jmsg.header.stamp.nanosec, np.array(jmsg.effort, dtype=float))
            )
            publish(messages)

        ctrl.commands.publish = record
        return ctrl

    def sim_bridge(self, name="sim_bridge", **params):
        from sim_bridge import bridge_node as m

        node = self.ros.create_node(name)
        return m.SimBridge(self.ros, node, self._values(m.PARAMS_FILE, m.SECTION, m.NODE_PARAMS, params))

    def task_manager(self, name="task_manager", **params):
        from hrp_qp_control.nodes import task_manager_node as m

        node = self.ros.create_node(name)
        params.setdefault("wait_for_controller", False)
        return m.TaskManagerNode(self.ros, node, self._values(m.PARAMS_FILE, m.SECTION, m.NODE_PARAMS, params))


def callbacks(node_obj) -> dict:
    """topic -> the subscription callback the node registered (its guard included), taking a
    message; a subscription of serialised bytes (rclpy's raw ones, the DDS backend's wire classes:
    the package's codec and wire topics) gets it serialised, as the middleware would hand it over."""
    return {s.topic_name: _taking_messages(s) for s in node_obj.node._subscriptions if s.topic_name != "/clock"}


def _taking_messages(sub):
    wire_class = getattr(sub, "msg_type", None)
    if getattr(wire_class, "__wire__", False):
        return lambda msg: sub.callback(wire_class.deserialize(msg.serialize()))
    if not getattr(sub, "raw", False):
        return sub.callback
    from rclpy.serialization import serialize_message

    return lambda msg: sub.callback(serialize_message(msg))


class Loop:
    """Lockstep: the simulator's state of tick k through the controller node's callbacks, then its
    command for k (the latest one published under stamp k) through the actuator model."""

    def __init__(self, harness: InProcess, controller):
        from hrp_qp_control.robot.description import RobotDescription
        from hrp_qp_control.ros import state_topics as st
        from sim_bridge.params import load_sim_params
        from sim_bridge.simulator import Simulator

        self.st, self.ctrl = st, controller
        self.desc = RobotDescription.load()
        self.sim = Simulator(self.desc, load_sim_params())
        msg = harness.ros.msgs.get
        self.JointState, self.Odometry = msg("sensor_msgs/msg/JointState"), msg("nav_msgs/msg/Odometry")
        cb = callbacks(controller)
        self.on_joints, self.on_odom = cb[st.JOINT_STATES], cb[st.ODOM]
        self._on_clock = next((s.callback for s in controller.node._subscriptions if s.topic_name == "/clock"), None)
        self.Clock = msg("rosgraph_msgs/msg/Clock")
        self.steps = 5
        self.heights = []

    @property
    def stamp(self) -> int:
        return int(round(self.sim.mj_data.time * 1e9))

    def clock(self) -> None:
        """The controller's sim time set to the simulator's, through its own /clock callback
        (use_sim_time)."""
        c = self.Clock()
        self.st.set_time_ns(c.clock, self.stamp)
        self._on_clock(c)

    def messages(self):
        s, st = self.sim.state(), self.st
        self.joints, self.odom = self.JointState(), self.Odometry()
        st.fill_joint_state(self.joints, self.stamp, self.desc.joint_names, s.q[7:], s.v[6:], s.tau_applied)
        st.fill_odometry(self.odom, self.stamp, s.base_pos, s.base_quat, s.base_lin_vel, s.base_ang_vel)
        return self.joints, self.odom

    def tick(self, corrupt=None) -> np.ndarray:
        """One control period; `corrupt(joints, odom)` may spoil the messages first. The applied command."""
        joints, odom = self.messages()
        if corrupt is not None:
            corrupt(joints, odom)
        stamp = self.stamp
        self.on_joints(joints)
        self.on_odom(odom)
        answers = [tau for s, tau in self.ctrl.published if s == stamp]
        assert answers, f"no command for t = {stamp / 1e9:.3f} s"
        self.sim.step(answers[-1], self.steps)
        self.heights.append(self.sim.state().q[2])
        return answers[-1]

    def run(self, seconds: float, **kw) -> list:
        return [self.tick(**kw) for _ in range(int(round(seconds / 0.005)))]


def start_process(bringup, name: str, argv: list[str]):
    """Start (or restart) one more node process in a launch_fixtures.Bringup, logs collected under `name`."""
    import subprocess
    import threading

    proc = subprocess.Popen(argv, env=bringup.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    bringup.procs[name] = proc
    sink = bringup.logs.setdefault(name, [])
    t = threading.Thread(target=bringup._pump, args=(proc, sink), daemon=True)
    t.start()
    bringup._pumps.append(t)
    return proc
