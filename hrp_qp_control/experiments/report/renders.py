"""The paper's Figs. 4 and 5: the robot mid-motion, rendered offscreen by MuJoCo.

One strip of snapshots per scenario (the passivity run's true configurations at the middle of
its phases after the first hold). MuJoCo picks its GL back end from MUJOCO_GL when it is imported,
so the rendering runs in a child process per back end tried: EGL, then OSMesa (Debian's
`libosmesa6`). Where neither loads the figures are skipped and the reason is one line.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np

BACKENDS = ("egl", "osmesa")
SNAPSHOTS = 4  # at most, per scenario
FIGURES = {"bowing": "fig4_bowing_snapshots.png", "lifting_feet": "fig5_lifting_feet_snapshots.png"}
SIZE = (360, 270)  # width, height of one snapshot


def snapshot_times(phases: list[dict], t_end: float) -> list[float]:
    """Middles of the phases after the first (the hold), at most SNAPSHOTS of them, evenly picked."""
    mids = [
        0.5 * (p["start_s"] + (p["end_s"] if p["end_s"] is not None else t_end))
        for p in phases[1:]
        if p["start_s"] is not None and p["start_s"] < t_end
    ]
    if len(mids) > SNAPSHOTS:
        mids = [mids[int(round(i))] for i in np.linspace(0, len(mids) - 1, SNAPSHOTS)]
    return mids


def requests(results) -> tuple[dict, str | None]:
    """({figure file: [(t, q), ...]}, the runs' robot) from the passivity runs' traces (q: pinocchio
    convention)."""
    out, robot = {}, None
    for r in results:
        if r.spec.mode != "passivity" or not r.trace or r.spec.scenario not in FIGURES:
            continue
        if r.spec.scenario == "bowing" and r.spec.gains != "a":
            continue
        t, q = r.trace["t"], r.trace["q"]
        shots = [
            (float(t[i]), q[i])
            for i in (int(np.searchsorted(t, ts)) for ts in snapshot_times(r.summary["phases"], float(t[-1])))
            if i < len(t)
        ]
        if shots:
            out[FIGURES[r.spec.scenario]] = shots
            robot = r.spec.robot
    return out, robot


def render_strips(shots: dict, out_dir: str, robot: str | None = None) -> list[str]:
    """In the child: each figure's snapshots side by side, with their times, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco

    from hrp_qp_control.controller.config import ControllerConfig
    from hrp_qp_control.robot.description import RobotDescription
    from hrp_qp_control.robot.state import pinocchio_to_mujoco

    desc = RobotDescription.load(robot or ControllerConfig.load("controller.yaml").robot)
    m = mujoco.MjModel.from_xml_path(str(desc.model_path))
    d = mujoco.MjData(m)
    jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in desc.joint_names]
    qadr = [m.jnt_qposadr[j] for j in jid]
    root = m.body_jntadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, desc.floating_base_body)]
    rq = m.jnt_qposadr[root]
    w, h = SIZE
    renderer = mujoco.Renderer(m, h, w)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.azimuth, cam.elevation = 3.2, 150.0, -12.0
    paths = []
    for name, items in shots.items():
        fig, axes = plt.subplots(1, len(items), figsize=(2.4 * len(items), 2.1), squeeze=False)
        for ax, (t, q) in zip(axes[0], items):
            qpos, _ = pinocchio_to_mujoco(np.asarray(q), np.zeros(len(q) - 1))
            d.qpos[rq : rq + 7] = qpos[:7]
            d.qpos[qadr] = qpos[7:]
            mujoco.mj_forward(m, d)
            cam.lookat[:] = [d.qpos[rq], d.qpos[rq + 1], 0.75]
            renderer.update_scene(d, camera=cam)
            ax.imshow(renderer.render())
            ax.set_title(f"t = {t:.1f} s", fontsize=8)
            ax.axis("off")
        fig.tight_layout()
        path = Path(out_dir) / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(str(path))
    renderer.close()
    return paths


def _child_main() -> None:
    shots, out_dir, robot = pickle.load(sys.stdin.buffer)
    sys.stdout.buffer.write(pickle.dumps(render_strips(shots, out_dir, robot)))


def robot_snapshots(results, out_dir) -> tuple[list[Path], str | None]:
    """Figs. 4-5 into out_dir: (paths, None), or ([], why they were skipped, one line)."""
    shots, robot = requests(results)
    if not shots:
        return [], "Figs. 4-5 not rendered: no passivity run of bowing (gain set a) or lifting_feet"
    tried = []
    for backend in BACKENDS:
        env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
        proc = subprocess.run(
            [sys.executable, "-c", "from hrp_qp_control.experiments.report.renders import _child_main; _child_main()"],
            input=pickle.dumps((shots, str(out_dir), robot)),
            capture_output=True,
            env=env,
            check=False,
        )
        if proc.returncode == 0:
            return [Path(p) for p in pickle.loads(proc.stdout)], None
        last = (proc.stderr.decode(errors="replace").strip().splitlines() or ["exit status %d" % proc.returncode])[-1]
        tried.append(f"{backend}: {last[:160]}")
    return [], "Figs. 4-5 skipped, no GL back end loads (" + "; ".join(tried) + ")"
