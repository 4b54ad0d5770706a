"""report.md's estimation errors: for runs on the estimated floating base (state_source
estimated), each run's base tilt, height and linear velocity errors against the truth (RMS and
max, estimation/errors.py), and the IMU noise they ran with."""

from __future__ import annotations


def estimation_section(runs: list[dict]) -> list[str]:
    """The section's lines, or none when no run estimated its base."""
    rows = [r for r in runs if r.get("estimation_error")]
    if not rows:
        return []
    pair = lambda e, scale, fmt: f"{fmt.format(e['rms'] * scale)} / {fmt.format(e['max'] * scale)}"
    lines = [
        "## Estimation errors",
        "",
        "The controller read the floating base estimated from the simulator's IMU and the legs "
        "(docs/estimation.md), not the simulator's; errors against the truth, RMS / max over the run.",
        "",
        "| run | tilt [mrad] | height [mm] | linear velocity [mm/s] | yaw [mrad] |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        e = r["estimation_error"]
        lines.append(
            f"| {r['name']} | {pair(e['tilt_rad'], 1e3, '{:.2f}')} | {pair(e['height_m'], 1e3, '{:.2f}')} | "
            f"{pair(e['linear_velocity_m_s'], 1e3, '{:.1f}')} | {pair(e['yaw_rad'], 1e3, '{:.2f}')} |"
        )
    imu = rows[0].get("imu")
    if imu:
        lines += [
            "",
            f"IMU: gyro {imu['gyro_noise_density']:g} rad/s/sqrt(Hz), bias walk {imu['gyro_bias_random_walk']:g}, "
            f"turn-on {imu['gyro_bias_initial']:g} rad/s; accelerometer {imu['accel_noise_density']:g} "
            f"m/s^2/sqrt(Hz), bias walk {imu['accel_bias_random_walk']:g}, turn-on {imu['accel_bias_initial']:g} "
            f"m/s^2; orientation {imu['orientation_noise']:g} rad; seed {imu['seed']}.",
        ]
    return [*lines, ""]
