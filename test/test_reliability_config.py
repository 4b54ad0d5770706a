"""Configuration errors at start-up, for each node process: an unknown or ill-typed parameter, a
missing model file, joints the MJCF lacks, an unreadable params file -> one FATAL line naming the
problem, exit code 2, no traceback."""

import subprocess
import sys

import pytest
import yaml

from hrp_qp_control.robot.description import RobotDescription
from hrp_qp_control.runtime.resources import config_path
from hrp_qp_control.ros.launch_support import child_env

pytestmark = pytest.mark.integration
MODULES = {
    "sim_bridge": "sim_bridge.bridge_node",
    "controller": "hrp_qp_control.nodes.controller_node",
    "task_manager": "hrp_qp_control.nodes.task_manager_node",
}
ROBOT_PARAM = {"sim_bridge": "robot", "controller": "robot", "task_manager": "robot"}
ILL_TYPED = {"sim_bridge": "control_period", "controller": "control_period", "task_manager": "update_period"}


@pytest.fixture(scope="module")
def robots(tmp_path_factory):
    d = tmp_path_factory.mktemp("robots")
    with open(config_path("robots/hrp5p_like.yaml")) as f:
        raw = yaml.safe_load(f)
    raw["model"] = str(RobotDescription.load().model_path)
    files = {}
    bad_joint = dict(raw, gear_ratios=dict(raw["gear_ratios"], NOT_IN_MJCF=100))
    no_model = dict(raw, model=str(d / "missing.xml"))
    for name, content in (("joints", bad_joint), ("no_model", no_model)):
        files[name] = d / f"{name}.yaml"
        files[name].write_text(yaml.safe_dump(content))
    return files


def _cases(robots):
    for node in MODULES:
        yield node, ["-p", "bogus_parameter:=1"], "bogus_parameter"
        yield (
            node,
            ["-p", f"{ILL_TYPED[node]}:=fast"],
            f"parameter '{ILL_TYPED[node]}': override 'fast' is not of the declared type float",
        )
        yield node, ["-p", f"{ROBOT_PARAM[node]}:={robots['no_model']}"], "model: file not found"
        yield (
            node,
            ["-p", f"{ROBOT_PARAM[node]}:={robots['joints']}"],
            "joint(s) ['NOT_IN_MJCF'] not actuated in hrp5p_like.xml",
        )
        yield node, ["--params-file", str(robots["no_model"].parent / "no_such_params.yaml")], "no_such_params.yaml"
        if node != "task_manager":
            yield (
                node,
                ["-p", "thread_priority:=100"],
                "thread_priority must be 0 (off) or an integer in [1, 99], got 100",
            )


def test_every_configuration_error_is_one_line_and_exit_2(robots):
    env = child_env()
    cases = list(_cases(robots))
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", MODULES[node], "--ros-args", *args],
            env=env,
            text=True,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        for node, args, _ in cases
    ]
    for (node, args, expected), proc in zip(cases, procs):
        out, _ = proc.communicate(timeout=120)
        lines = out.strip().splitlines()
        fatal = [l for l in lines if "[FATAL]" in l]
        assert proc.returncode == 2, (node, args, out)
        assert "Traceback" not in out, (node, args, out)
        assert len(fatal) == 1 and expected in fatal[0] and f"[{node}]" in fatal[0], (node, args, out)
