"""`hrpqp reproduce --quick` with short runs: the files, summary.json's documented keys, the MCAP
logs read back (mcap reader, rosbags' independent CDR decoder), the report's claims table."""

import json
import math

import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.metadata import QosDurability, QosReliability
from rosbags.typesys import Stores, get_typestore

from hrp_qp_control.cli import main as hrpqp
from hrp_qp_control.cli.reproduce import DEFAULT_SETUP, SCENARIO_KEYS, SUMMARY_KEYS
from hrp_qp_control.experiments.report.runs import RunSpec
from hrp_qp_control.experiments.setups import SETUPS
from hrp_qp_control.ros import mcap_log
from hrp_qp_control.ros.mcap_log import DIAGNOSTICS_PERIOD_S, MARKERS_PERIOD_S, McapLog, new

pytestmark = pytest.mark.slow

# Long enough for the left foot to lift (phase 4 starts at 6.5 s), so every metric has data.
DURATION = 7.5
MODES = ("none", "decoupled", "passivity")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    import io
    from contextlib import redirect_stdout

    stdout = io.StringIO()
    with redirect_stdout(stdout):
        rc = hrpqp(["reproduce", "--quick", "--duration", str(DURATION), "--jobs", "2", "--out", str(out)])
    return out, rc, stdout.getvalue()


def finite_leaves(value, where=""):
    if isinstance(value, dict):
        for k, v in value.items():
            yield from finite_leaves(v, f"{where}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from finite_leaves(v, f"{where}[{i}]")
    else:
        yield where, value


def test_writes_the_documented_files(quick_run):
    out, rc, stdout = quick_run
    assert rc == 0
    for name in [
        "summary.json",
        "report.md",
        "fig6_com_base_height.png",
        "fig7_right_hand.png",
        "fig8_left_foot.png",
        "fig9_left_normal_force.png",
    ] + [f"{RunSpec('lifting_feet', m, setup=DEFAULT_SETUP).name}.mcap" for m in MODES]:
        assert (out / name).stat().st_size > 0, name
    assert not (out / "fig3_chest_pitch.png").exists()  # --quick has no bowing runs
    assert f"report: {out / 'report.md'}" in stdout
    for m in MODES:
        assert RunSpec("lifting_feet", m, setup=DEFAULT_SETUP).name in stdout


def test_summary_has_every_documented_key_with_finite_values(quick_run):
    out, _, _ = quick_run
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["torque_scale"] == 0.9 and summary["settings"]["mass_error"] == 0.10
    runs = summary["runs"]
    assert [r["mode"] for r in runs] == list(MODES)
    for run in runs:
        for key in SUMMARY_KEYS + SCENARIO_KEYS[run["scenario"]]:
            assert key in run, (run["name"], key)
            for where, v in finite_leaves(run[key], key):
                if where.startswith("phases[") and where.endswith("end_s"):
                    continue  # null for the phase running when the run was cut short
                assert v is not None, (run["name"], where)
                if isinstance(v, float):
                    assert math.isfinite(v), (run["name"], where)
        assert run["duration_s"] == pytest.approx(DURATION) or run["fell"]
        assert run["left_foot_lifted_s"] > 0.0


def test_mcap_reads_back_with_the_counts_written(quick_run):
    out, _, _ = quick_run
    ts = get_typestore(Stores.ROS2_JAZZY)
    for run in json.loads((out / "summary.json").read_text())["runs"]:
        written = run["mcap"]["messages"]
        counts, last = {}, {}
        with open(out / run["mcap"]["file"], "rb") as f:
            reader = make_reader(f)
            assert reader.get_header().profile == "ros2"
            for schema, channel, message in reader.iter_messages():
                assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
                assert "offered_qos_profiles" in channel.metadata
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                last[channel.topic] = (schema.name, message)
        assert counts == written
        ticks = run["ticks"]
        for topic in (
            "/clock",
            "/joint_states",
            "/floating_base/odom",
            "/foot_wrenches/left",
            "/foot_wrenches/right",
            "/joint_commands",
            "/effort_controller/commands",
            "/controller/com",
            "/controller/desired/com",
            "/tf",
        ):
            assert counts[topic] == ticks, topic
        assert counts["/diagnostics"] == math.ceil(ticks / round(DIAGNOSTICS_PERIOD_S / 0.005))
        # the robot for viewers (docs/visualization.md): its URDF and fixed joints once, the markers
        assert counts["/robot_description"] == counts["/tf_static"] == 1
        assert counts["/controller/markers"] == math.ceil(ticks / round(MARKERS_PERIOD_S / 0.005))
        # the task manager sent the initial holds and each phase's trajectories
        assert counts["/controller/reference/cartesian"] >= 6 and counts["/controller/reference/posture"] >= 1
        assert counts["/task_manager/status"] >= 4  # one per phase reached at least
        # rosbags' own CDR decoder reads our bytes back: the last odometry is the run's final base
        name, msg = last["/floating_base/odom"]
        odom = ts.deserialize_cdr(msg.data, name)
        assert odom.header.frame_id == "world" and odom.child_frame_id == "base_link"
        assert odom.pose.pose.position.z == run["base_height_final"]
        assert msg.log_time == round((ticks - 1) * 0.005 * 1e9)  # sim-time stamps
        name, msg = last["/joint_states"]
        js = ts.deserialize_cdr(msg.data, name)
        assert len(js.name) == len(js.position) == len(js.effort) == 35
        # a rosbag2 reader opens the single file (no metadata.yaml) and parses the recorded QoS
        with Reader(out / run["mcap"]["file"]) as bag:
            assert bag.message_count == sum(written.values())
            qos = {c.topic: c.ext.offered_qos_profiles[0] for c in bag.connections}
        assert qos["/clock"].reliability == QosReliability.BEST_EFFORT and qos["/clock"].depth == 1
        assert qos["/joint_commands"].reliability == QosReliability.RELIABLE
        assert qos["/task_manager/status"].durability == QosDurability.TRANSIENT_LOCAL
        # the hands-up trajectory as the task manager node sends it: one task, sampled on the grid
        name, msg = last["/controller/reference/cartesian"]
        traj = ts.deserialize_cdr(msg.data, name)
        assert len(traj.joint_names) == 1 and traj.header.frame_id == "world" and len(traj.points) >= 1


def test_report_has_the_runs_and_the_claims(quick_run):
    out, _, _ = quick_run
    text = (out / "report.md").read_text()
    for m in MODES:
        assert f"| {RunSpec('lifting_feet', m, setup=DEFAULT_SETUP).name} |" in text
    assert "| paper's claim | our numbers | verdict |" in text
    assert "Why our results may differ" in text
    assert "![fig9_left_normal_force.png](fig9_left_normal_force.png)" in text
    assert f"Set-up **{DEFAULT_SETUP}**: {SETUPS[DEFAULT_SETUP].summary}." in text
    assert "| Stability margin: the decoupled term's stability limit" in text
    assert "ΔFz left, CoM over left, 0.5 s peak [N]" in text and "anti-windup active [%]" in text
    # Fig. 5 (lifting feet mid-motion) rendered offscreen, or the one line that says why not
    settings = json.loads((out / "summary.json").read_text())["settings"]
    if settings["renders"] == "rendered":
        assert (out / "fig5_lifting_feet_snapshots.png").stat().st_size > 0
        assert "![fig5_lifting_feet_snapshots.png](fig5_lifting_feet_snapshots.png)" in text
    else:
        assert settings["renders"].startswith("Figs. 4-5 skipped, no GL back end loads") and settings["renders"] in text


def test_mcap_writing_starts_no_dds(tmp_path):
    path = tmp_path / "two.mcap"
    with McapLog(path) as log:
        log.add_topic("/chatter", "std_msgs/msg/String")
        log.write("/chatter", new("std_msgs/msg/String", data="a"), 0)
        log.write("/chatter", new("std_msgs/msg/String", data="b"), 5_000_000)
    from hrp_qp_control.ros.middleware import dds_backend

    assert dds_backend._context is None  # no participant was created
    with open(path, "rb") as f:
        datas = [
            get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(m.data, s.name).data
            for s, _, m in make_reader(f).iter_messages()
        ]
    assert datas == ["a", "b"]
    assert mcap_log.qos_profiles_yaml(mcap_log.CLOCK_QOS).count("best_effort") == 1


def bowing(mode, gains, err, completed=True):
    return {
        "scenario": "bowing",
        "mode": mode,
        "name": f"bowing_{gains}_{mode}",
        "gain_set": gains,
        "completed": completed,
        "fell": False,
        "chest_pitch_final_error_deg": err,
        "torque_limit_violations": 0,
    }


def lifting(mode, fell=False, gap=50.0, violations=0, com_rms=0.003):
    return {
        "scenario": "lifting_feet",
        "mode": mode,
        "name": f"lifting_feet_{mode}",
        "completed": not fell,
        "fell": fell,
        "duration_s": 24.0,
        "scenario_phase": "completed",
        "torque_limit_violations": violations,
        "com_xy_rms_m": com_rms,
        "normal_force_gap_mean_N": {"left": gap / 4, "right": gap / 4},  # diluted by the other phases
        "normal_force_gap_by_phase": {
            "com_over_left": {
                "left": {
                    "mean_N": 0.8 * gap,
                    "p99_N": 1.2 * gap,
                    "peak_avg_N": gap,
                    "peak_avg_end_s": 13.0,
                    "expected_mean_N": 700.0,
                    "measured_mean_N": 700.0 - 0.8 * gap,
                }
            }
        },
        "normal_force_discrepancy_max_N": 4 * gap,
    }


def verdicts(summaries):
    from hrp_qp_control.experiments.report.report_md import claims

    return [v for _, _, v in claims(summaries)]


def test_claim_verdicts_follow_the_numbers():
    paper_like = [
        bowing("none", "a", 4.0),
        bowing("decoupled", "a", 0.1),
        bowing("passivity", "a", 0.05),
        bowing("none", "b", 1.5),
        bowing("decoupled", "b", 0.1),
        bowing("passivity", "b", 0.05),
        lifting("none", com_rms=0.006),
        lifting("decoupled", fell=True, gap=500.0, violations=3),
        lifting("passivity"),
    ]
    assert verdicts(paper_like)[:7] == ["holds"] * 7
    assert verdicts(paper_like)[7].startswith("not run: `hrpqp margin --json FILE`")  # no margin given
    # ID as good as the integral controllers, gains b no better, an integral run short of zero error
    contrary = [
        bowing("none", "a", 0.2),
        bowing("decoupled", "a", 0.1),
        bowing("passivity", "a", 0.8),
        bowing("none", "b", 0.3),
        bowing("decoupled", "b", 0.1),
        bowing("passivity", "b", 0.05),
        lifting("none", fell=True),
        lifting("decoupled", gap=40.0),
        lifting("passivity", violations=2),
    ]
    assert verdicts(contrary)[:7] == [
        "does not hold",
        "does not hold",
        "partly holds",
        "does not hold",
        "does not hold",
        "does not hold",
        "not observed",
    ]
    # a fall without the force discrepancy is half the claim
    assert verdicts([lifting("decoupled", fell=True, gap=40.0), lifting("passivity")])[3] == "partly holds"
    assert verdicts([lifting("passivity")])[:3] == ["not run"] * 3


def test_margin_row_reads_the_intervals_of_the_set_up_run_without_anti_windup():
    from hrp_qp_control.experiments.report.report_md import margin_claim

    margin = {
        "setups": ["table2_fd", "current"],
        "modes": ["decoupled", "passivity"],
        "anti_windups": ["vector", "none"],
        "grid": [30.0, 500.0],
        "seeds": [0, 1, 2],
        "limit_interval": {
            "table2_fd": {
                "decoupled": {"none": [30.0, 50.0], "vector": [300.0, 400.0]},
                "passivity": {"none": [400.0, 450.0], "vector": [400.0, 450.0]},
            },
            "current": {
                "decoupled": {"none": [500.0, None], "vector": [500.0, None]},
                "passivity": {"none": [500.0, None], "vector": [500.0, None]},
            },
        },
    }
    _, ours, verdict = margin_claim(margin, "table2_fd")
    assert verdict == "holds"  # read without the anti-windup, the paper's controller
    assert ours.startswith("decoupled [30, 50), passivity [400, 450) (table2_fd, anti-windup none, 3 seeds)")
    assert "other set-ups: current: decoupled >= 500 (the top), passivity >= 500 (the top)" in ours
    assert margin_claim(margin, "current")[2] == "not shown: both stable over the whole grid"
    assert margin_claim(margin, "table2")[2] == "not run for set-up table2 (the margin file has table2_fd, current)"


def test_sweep_failures_name_their_reason():
    from hrp_qp_control.experiments.report.report_md import sweep_failures

    def run(mode, **kw):
        r = {
            "mode": mode,
            "success": False,
            "fell": False,
            "torque_limit_violations": 0,
            "duration_s": 24.0,
            "scenario_phase": "5/9 left_down",
        }
        r.update(kw)
        return r

    sweep = {
        "modes": ["none", "passivity"],
        "runs": [
            run("none"),
            run("none"),
            run("none", fell=True, scenario_phase="6/9 com_over_left"),
            run("none", torque_limit_violations=4),
            run("passivity", success=True),
        ],
    }
    assert sweep_failures(sweep) == [
        "- none: 2 not completed by 24 s (in 5/9 left_down); 1 fell in 6/9 com_over_left; 1 exceeded the torque limits"
    ]
