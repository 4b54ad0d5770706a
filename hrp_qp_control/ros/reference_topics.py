"""The task_manager -> controller contract: sampled task references and task/contact settings.

  /controller/reference/cartesian  trajectory_msgs/MultiDOFJointTrajectory  one task per message
      joint_names = [task] (a pose task, or `com`), header.frame_id `world`, header.stamp = the sim
      time the reference takes effect (t0); point k is the reference at t0 + k T on the controller's
      grid: transforms[0] = position + orientation, velocities[0] = (linear, angular world rates),
      accelerations[0] likewise; after the last point the last pose is held at rest.
  /controller/reference/posture    trajectory_msgs/JointTrajectory  the same for the posture task
      (all joints of the robot description: positions, velocities, accelerations).
  /controller/task_settings        diagnostic_msgs/DiagnosticArray  reliable, transient local
      the full set of settings, one DiagnosticStatus per item, each with the sim time it takes
      effect (`stamp_ns`): `contact/<sole>` {active}, `gains/<task>` {kp, kv}, `weight/<task>` {weight};
      and `sync/task_manager` {final_until_ns, cartesian_references, posture_references}: every
      reference and setting taking effect at or before final_until_ns has been published, and
      that many reference messages so far (sent after each update, a heartbeat).

Lockstep determinism: the controller applies each reference and each setting at its stamp (the
task manager stamps them `reference_lead` ahead of the state it computed them from), never at
"whenever the message arrived". In lockstep the controller also waits (bounded) before stepping
the state at t until the task manager's sync says everything due by t is published and received,
so a slow task manager cannot make two runs differ; a reference arriving after its stamp anyway
is applied at once and counted as late.
At one stamp, settings are applied before references (the task manager releases a sole, which
makes the controller hold that foot, before it sends the foot's trajectory).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrp_qp_control.controller.reference import Sample, Samples, sample_many
from hrp_qp_control.robot.state import rotation_to_quaternion, rotations_to_quaternions
from .conversions import set_time_ns
from .middleware import trajectory_wire as wire
from .middleware.profiles import QosSpec

CARTESIAN_REFERENCE = "/controller/reference/cartesian"
POSTURE_REFERENCE = "/controller/reference/posture"
TASK_SETTINGS = "/controller/task_settings"
REFERENCE_QOS = QosSpec(reliable=True, depth=100)  # both reference topics
SETTINGS_QOS = QosSpec(reliable=True, depth=20, transient_local=True)

_I3 = np.eye(3)
_Z3 = np.zeros(3)


class SampledReference:
    """A task reference given by samples on a time grid (t0 + k period); holds the last at rest."""

    def __init__(self, t0_ns: int, period_ns: int, pos, vel, acc, rot=None, omega=None, domega=None):
        self.t0_ns, self.period_ns = int(t0_ns), int(period_ns)
        self.pos, self.vel, self.acc = (np.asarray(a, dtype=float) for a in (pos, vel, acc))
        self.rot = None if rot is None else np.asarray(rot, dtype=float)
        self.omega = None if omega is None else np.asarray(omega, dtype=float)
        self.domega = None if domega is None else np.asarray(domega, dtype=float)
        n = len(self.pos)
        if n == 0:
            raise ValueError("a sampled reference needs at least one sample")
        self.t_start = self.t0_ns * 1e-9
        self.t_end = (self.t0_ns + (n - 1) * self.period_ns) * 1e-9
        zero = np.zeros_like(self.pos[-1])
        last = n - 1
        self._final = Sample(
            pos=self.pos[last],
            vel=zero,
            acc=zero,
            rot=None if self.rot is None else self.rot[last],
            omega=None if self.rot is None else _Z3,
            domega=None if self.rot is None else _Z3,
        )

    def __len__(self):
        return len(self.pos)

    def sample(self, t: float) -> Sample:
        k = max(0, int(round((t * 1e9 - self.t0_ns) / self.period_ns)))
        if k >= len(self.pos) - 1:
            return self._final
        if self.rot is None:
            return Sample(pos=self.pos[k], vel=self.vel[k], acc=self.acc[k])
        assert self.omega is not None and self.domega is not None  # set with rot
        return Sample(
            pos=self.pos[k],
            vel=self.vel[k],
            acc=self.acc[k],
            rot=self.rot[k],
            omega=self.omega[k],
            domega=self.domega[k],
        )


def grid_times(ref, t0_ns: int, period_ns: int, max_samples: int = 100_000) -> np.ndarray:
    """Offsets k period (ns, int64) from t0 up to the reference's end (`t_end`; one sample without)."""
    t_end = getattr(ref, "t_end", None)
    n = 1 if t_end is None else int(np.ceil(max(0.0, t_end * 1e9 - t0_ns) / period_ns - 1e-9)) + 1
    if n > max_samples:
        raise ValueError(f"reference of {n} samples exceeds {max_samples}")
    return np.arange(n, dtype=np.int64) * period_ns


def _grid(ref, t0_ns: int, period_ns: int) -> tuple[np.ndarray, Samples]:
    offsets = grid_times(ref, t0_ns, period_ns)
    return offsets, sample_many(ref, (t0_ns + offsets) * 1e-9)


def _rows(values, n: int, width: int) -> np.ndarray:
    """(n, width) floats: `values`, or zeros where the reference has none (a rate's None)."""
    return np.zeros((n, width)) if values is None else np.asarray(values, dtype=float).reshape(n, width)


def _table(samples: Samples, n: int) -> np.ndarray:
    """(n, 19) plain floats of pose samples: translation, rotation (x, y, z, w), velocity, acceleration."""
    rot = samples.rot
    quat = np.tile(rotation_to_quaternion(_I3), (n, 1)) if rot is None else rotations_to_quaternions(rot)
    rows = (_rows(getattr(samples, f), n, 3) for f in ("vel", "omega", "acc", "domega"))
    return np.hstack([_rows(samples.pos, n, 3), quat, *rows])


def cartesian_reference_bytes(task: str, ref, t0_ns: int, period_ns: int) -> bytes:
    """The CDR bytes of the MultiDOFJointTrajectory of `ref` sampled from t0 (see module doc)."""
    offsets, samples = _grid(ref, t0_ns, period_ns)
    return wire.encode_multi_dof(t0_ns, "world", [task], _table(samples, len(offsets)), offsets)


def _check_grid(times: np.ndarray, period_ns: int) -> None:
    """Point k must be at k periods from the stamp (the controller's grid)."""
    step = int(times[1] - times[0]) if len(times) > 1 else period_ns
    if step != period_ns:
        raise ValueError(f"samples every {step} ns, the controller runs every {period_ns} ns")
    if (times != np.arange(len(times)) * period_ns).any():
        raise ValueError(f"point k must be k * {period_ns} ns from the stamp (the controller's grid)")


def decode_cartesian_reference(data: bytes, period_ns: int) -> tuple[str, SampledReference]:
    """(task, reference) of a /controller/reference/cartesian message's bytes; ValueError if malformed."""
    traj = wire.decode_multi_dof(data)
    if len(traj.names) != 1:
        raise ValueError(f"expected one task name, got {list(traj.names)}")
    if not len(traj.values):
        raise ValueError(wire.MULTI_DOF_SHAPE)
    _check_grid(traj.time_from_start_ns, period_ns)
    table = traj.values
    if not np.all(np.isfinite(table)):
        raise ValueError("non-finite sample")
    with np.errstate(invalid="ignore", divide="ignore"):
        rot = _rotations(table[:, 3:7])
    if not np.all(np.isfinite(rot)):
        raise ValueError("non-finite sample")
    pos, vel, omega, acc, domega = (table[:, i : i + 3] for i in (0, 7, 10, 13, 16))
    return traj.names[0], SampledReference(traj.stamp_ns, period_ns, pos, vel, acc, rot, omega, domega)


def _rotations(q_xyzw: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of n quaternions (x, y, z, w), normalised first."""
    x, y, z, w = (q_xyzw / np.sqrt(np.einsum("ij,ij->i", q_xyzw, q_xyzw))[:, None]).T
    return np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - z * w),
            2 * (x * z + y * w),
            2 * (x * y + z * w),
            1 - 2 * (x * x + z * z),
            2 * (y * z - x * w),
            2 * (x * z - y * w),
            2 * (y * z + x * w),
            1 - 2 * (x * x + y * y),
        ],
        axis=1,
    ).reshape(-1, 3, 3)


def posture_reference_bytes(joint_names, ref, t0_ns: int, period_ns: int) -> bytes:
    """The CDR bytes of the JointTrajectory of the posture reference `ref` sampled from t0."""
    offsets, samples = _grid(ref, t0_ns, period_ns)
    if samples.pos is None:
        raise ValueError("a posture reference's samples need joint positions")
    n, m = len(offsets), len(joint_names)
    pos, vel, acc = (_rows(getattr(samples, f), n, m) for f in ("pos", "vel", "acc"))
    return wire.encode_joint_trajectory(t0_ns, "", joint_names, pos, vel, acc, offsets)


def decode_posture_reference(data: bytes, joint_order, period_ns: int) -> SampledReference:
    """The posture reference in description joint order (`joint_order`: state_input.JointMap)."""
    traj = wire.decode_joint_trajectory(data)
    if not len(traj.values):
        raise ValueError("no points")
    _check_grid(traj.time_from_start_ns, period_ns)
    perm = joint_order.permutation(list(traj.names))
    n = len(traj.names)
    pos, vel, acc = (traj.values[:, i * n : (i + 1) * n][:, perm] for i in range(3))
    if not np.all(np.isfinite(traj.values)):
        raise ValueError("non-finite sample")
    return SampledReference(traj.stamp_ns, period_ns, pos, vel, acc)


# --- settings ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Setting:
    """One item of /controller/task_settings: `kind` contact|gains|weight, `name` sole or task."""

    kind: str
    name: str
    stamp_ns: int
    values: tuple  # ((key, value), ...) with float/bool values

    @property
    def key(self) -> tuple[str, str]:
        return self.kind, self.name

    def value(self, key: str):
        return dict(self.values)[key]


SETTING_KINDS = {"contact": ("active",), "gains": ("kp", "kv"), "weight": ("weight",)}


@dataclass(frozen=True)
class Sync:
    """The task manager's heartbeat: what it has published so far."""

    final_until_ns: int
    cartesian_references: int
    posture_references: int


def settings_msg(msg_types, settings, stamp_ns: int, sync: Sync | None = None):
    Array, Status, KeyValue = msg_types
    msg = Array()
    set_time_ns(msg.header.stamp, stamp_ns)
    status = []
    if sync is not None:
        status.append(
            Status(
                name="sync/task_manager",
                message="",
                hardware_id="",
                values=[
                    KeyValue(key=k, value=str(int(getattr(sync, k))))
                    for k in ("final_until_ns", "cartesian_references", "posture_references")
                ],
            )
        )
    for s in sorted(settings, key=lambda s: s.key):
        values = [KeyValue(key=k, value=_text(v)) for k, v in s.values]
        values.append(KeyValue(key="stamp_ns", value=str(int(s.stamp_ns))))
        status.append(Status(name=f"{s.kind}/{s.name}", message="", hardware_id="", values=values))
    msg.status = status
    return msg


def _text(v) -> str:
    return ("true" if v else "false") if isinstance(v, bool) else repr(float(v))


def decode_settings(msg) -> tuple[list[Setting], Sync | None]:
    out, sync = [], None
    for st in msg.status:
        kind, _, name = st.name.partition("/")
        if kind == "sync":
            kv = {v.key: v.value for v in st.values}
            try:
                sync = Sync(int(kv["final_until_ns"]), int(kv["cartesian_references"]), int(kv["posture_references"]))
            except (KeyError, ValueError) as e:
                raise ValueError(f"setting '{st.name}': bad or missing value ({e})") from None
            continue
        if kind not in SETTING_KINDS or not name:
            raise ValueError(f"unknown setting '{st.name}'")
        kv = {v.key: v.value for v in st.values}
        try:
            stamp = int(kv.pop("stamp_ns"))
            values: tuple[tuple[str, bool | float], ...]
            if kind == "contact":
                values = (("active", {"true": True, "false": False}[kv["active"]]),)
            else:
                values = tuple((k, float(kv[k])) for k in SETTING_KINDS[kind])
        except (KeyError, ValueError) as e:
            raise ValueError(f"setting '{st.name}': bad or missing value ({e})") from None
        if kind != "contact" and not all(np.isfinite(v) for _, v in values):
            raise ValueError(f"setting '{st.name}': non-finite value")
        out.append(Setting(kind, name, stamp, values))
    return out, sync
