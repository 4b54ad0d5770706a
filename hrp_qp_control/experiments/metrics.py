"""Per-scenario metrics from per-tick records (the closed loop's TickLog plus the desired values).

Actual task values are replayed from the simulator's configurations through the exact model
(no mass error): the robot's true CoM and frames, not the controller's estimate of them.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hrp_qp_control.tasking.task_manager import ConfigurationMeasure


def pitch_deg(R: np.ndarray) -> float:
    """World pitch (about y) of a rotation, roll-pitch-yaw convention R = Rz Ry Rx."""
    return float(np.degrees(pin.rpy.matrixToRpy(np.asarray(R))[1]))


def replay(measure: ConfigurationMeasure, q_log: np.ndarray, tasks) -> dict:
    """task -> (positions (n, 3), rotations (n, 3, 3) or None for the CoM) along logged configurations."""
    samples = [measure(q) for q in q_log]
    return {
        t: (np.array([s[t].pos for s in samples]), None if t == "com" else np.array([s[t].rot for s in samples]))
        for t in tasks
    }


def _last_block(mask: np.ndarray) -> tuple[int, int]:
    """[start, stop) of the last run of True in mask."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        raise ValueError("no samples in the requested interval")
    stop = idx[-1] + 1
    gaps = np.flatnonzero(np.diff(idx) > 1)
    start = idx[gaps[-1] + 1] if gaps.size else idx[0]
    return int(start), int(stop)


def bowing_metrics(t, pitch_desired_deg, pitch_actual_deg, window: float = 0.5) -> dict:
    """chest_pitch_final_error_deg: mean |desired - actual| over the last `window` s of the hold
    at the peak desired pitch; chest_pitch_max_deg: the largest actual pitch."""
    t, des, act = (np.asarray(x, dtype=float) for x in (t, pitch_desired_deg, pitch_actual_deg))
    start, stop = _last_block(np.abs(des - des.max()) < 1e-6)
    tail = (t >= t[stop - 1] - window) & (np.arange(t.size) >= start) & (np.arange(t.size) < stop)
    return {
        "chest_pitch_final_error_deg": float(np.mean(np.abs(des[tail] - act[tail]))),
        "chest_pitch_max_deg": float(act.max()),
        "chest_pitch_hold_s": float(t[stop - 1] - t[start]),
    }


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1)))) if len(e) else float("nan")


def lifting_feet_metrics(
    t,
    com_desired,
    com_actual,
    right_hand_desired,
    right_hand_actual,
    left_foot_desired,
    left_foot_actual,
    left_lifted,
    normal_expected,
    normal_measured,
    settle_time: float,
) -> dict:
    """com_xy_rms_m (whole run), right_hand_final_error_m (last tick), left_foot_rms_m (while the
    left sole is released), normal_force_discrepancy_max_N (max over soles of |QP - measured| sole
    normal force from `settle_time` on, and its 99th percentile over ticks and soles). Arrays are
    per tick; forces (n, n_soles). A task the robot lacks (its arrays None) has no metric."""
    t = np.asarray(t, dtype=float)
    lifted = np.asarray(left_lifted, dtype=bool)
    com_err = np.asarray(com_desired)[:, :2] - np.asarray(com_actual)[:, :2]
    gap = np.abs(np.asarray(normal_expected) - np.asarray(normal_measured))[t >= settle_time]
    out = {"com_xy_rms_m": _rms(com_err)}
    if right_hand_desired is not None:
        hand_err = np.asarray(right_hand_desired)[-1] - np.asarray(right_hand_actual)[-1]
        out["right_hand_final_error_m"] = float(np.linalg.norm(hand_err))
    if left_foot_desired is not None:
        out["left_foot_rms_m"] = _rms((np.asarray(left_foot_desired) - np.asarray(left_foot_actual))[lifted])
    return {
        **out,
        "left_foot_lifted_s": float(np.count_nonzero(lifted) * (t[1] - t[0])) if t.size > 1 else 0.0,
        "normal_force_discrepancy_max_N": float(gap.max()) if gap.size else float("nan"),
        # the max is one tick's spike; the percentile shows the discrepancy the robot lives with
        "normal_force_discrepancy_p99_N": float(np.percentile(gap, 99)) if gap.size else float("nan"),
    }


GAP_WINDOW_S = 0.5  # the moving average whose peak reads a sustained gap, not one tick's impact


def normal_force_gap_by_phase(t, expected, measured, sole_names, phases, window: float = GAP_WINDOW_S) -> dict:
    """{phase: {sole: stats}} of the gap |QP-expected - measured| sole normal force (arrays
    (n, n_soles), per tick) over each scenario phase's ticks (`phases`: (name, start, end or None
    while running)): mean, 99th percentile, the peak of its `window` moving average (the phase's
    mean if shorter) and where that window ends, and the means of both forces. Phases without
    ticks are left out."""
    t = np.asarray(t, dtype=float)
    expected, measured = np.asarray(expected, dtype=float), np.asarray(measured, dtype=float)
    gap = np.abs(expected - measured)
    dt = t[1] - t[0] if t.size > 1 else 1.0
    w = max(1, int(round(window / dt)))
    out = {}
    for name, start, end in phases:
        sel = (t >= start) & (t < (np.inf if end is None else end))
        idx = np.flatnonzero(sel)
        if not idx.size:
            continue
        per_sole = {}
        for i, sole in enumerate(sole_names):
            g = gap[idx, i]
            if g.size >= w:
                c = np.cumsum(np.concatenate([[0.0], g]))
                avg = (c[w:] - c[:-w]) / w
                k = int(np.argmax(avg))
                peak, peak_t = float(avg[k]), float(t[idx[k + w - 1]])
            else:
                peak, peak_t = float(g.mean()), float(t[idx[-1]])
            per_sole[sole] = {
                "mean_N": float(g.mean()),
                "p99_N": float(np.percentile(g, 99)),
                "peak_avg_N": peak,
                "peak_avg_end_s": peak_t,
                "expected_mean_N": float(expected[idx, i].mean()),
                "measured_mean_N": float(measured[idx, i].mean()),
            }
        out[name] = per_sole
    return out
