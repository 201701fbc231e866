"""The robot's wire: channel names, what each message carries, and how a message is checked.

Convention (docs/wire.md has the table): one channel per arm and per hand, named after the
arm. An arm is a run of 7 consecutive driven joints (the Panda's `kPandaArmNumJoints`); the
robot's joint vector is the arms' joints in order. Its name is the joints' model scope in
capitals when the joints are scoped (``right::panda_joint1`` -> ``RIGHT``), else ``ARM1``,
``ARM2``... (the humanoid's q1..q7, q8..q14). Hand i is contact i, on arm i.

| channel | message | from -> to | rate |
|---|---|---|---|
| ``PANDA_STATUS_<ARM>`` | lcmt_panda_status | station -> controller | wire rate (1 kHz) |
| ``PANDA_COMMAND_<ARM>`` | lcmt_panda_command (torque mode) | controller -> station | one per status |
| ``FT_<ARM>`` | lcmt_force_torque | station -> controller | wire rate |
| ``OBJECT_IMPEDANCE_REFERENCE`` | lcmt_scope [q* (nv, rad); y* (7: p m, quat wxyz)] | anyone -> controller | when changed |

Times: ``utime`` (and lcmt_force_torque's ``timestamp``) is the station's simulated time in
microseconds, the time of the sample; a command carries the utime of the status it answers.
An F/T message whose sample is repeated (the F/T driver's counter stopped) keeps the
timestamp of the repeated sample: it is stale. ``robot_utime`` of a status is the station's
CLOCK_MONOTONIC (us) when it was sent (the controller reads it only to tell whether its
command left before the next status).

The F/T message carries what the controller's ``hand_wrench_measured`` input takes: the
wrench the hand applies ON the object, force (N) and moment about the contact point (N m),
both in the ground frame N (not the sensor frame: the station's sensor model resolves it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from drake import lcmt_force_torque, lcmt_panda_command, lcmt_panda_status, lcmt_scope

ARM_JOINTS = 7  # pydrake.manipulation.kPandaArmNumJoints
REFERENCE_CHANNEL = "OBJECT_IMPEDANCE_REFERENCE"

# Why a message is refused (counted per channel in summary.json's wire_refused).
REFUSED_SIZE = "wrong size"
REFUSED_NONFINITE = "non-finite"
REFUSED_MODE = "not torque mode"
REFUSED_QUATERNION = "not a unit quaternion"
REFUSED_UNDECODABLE = "not decodable"  # bytes that are not the channel's message type


def us(t: float) -> int:
    """Seconds to integer microseconds (the messages' utime)."""
    return int(round(t * 1e6))


@dataclass(frozen=True)
class WireLayout:
    """The arms and hands of a robot on the wire (module docstring).

    - ``arms``: arm names, in order; arm a drives joints [7a, 7a + 7);
    - ``joint_names``: the robot's driven joints (the controller's order);
    - ``num_hands``: contacts (one hand per arm)."""

    arms: tuple
    joint_names: tuple

    @classmethod
    def of(cls, joint_names, contact_types) -> "WireLayout":
        names = list(joint_names)
        types = list(contact_types)
        if len(names) % ARM_JOINTS or not names:
            raise ValueError(f"the wire carries 7-joint arms; this robot drives {len(names)} "
                             "joints")
        n_arms = len(names) // ARM_JOINTS
        if types != ["hand"] * n_arms:
            raise ValueError(f"the wire carries one hand (6-D F/T sensor) per arm; this robot "
                             f"has contacts {types} on {n_arms} arms")
        arms = []
        for a in range(n_arms):
            group = names[ARM_JOINTS * a: ARM_JOINTS * (a + 1)]
            scopes = {n.split("::")[0] for n in group if "::" in n}
            arms.append(scopes.pop().upper() if len(scopes) == 1 and all("::" in n for n in group)
                        else f"ARM{a + 1}")
        if len(set(arms)) != len(arms):
            arms = [f"ARM{a + 1}" for a in range(n_arms)]
        return cls(tuple(arms), tuple(names))

    @property
    def num_arms(self) -> int:
        return len(self.arms)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def joints(self, a: int) -> slice:
        return slice(ARM_JOINTS * a, ARM_JOINTS * (a + 1))

    def status_channel(self, a: int) -> str:
        return f"PANDA_STATUS_{self.arms[a]}"

    def command_channel(self, a: int) -> str:
        return f"PANDA_COMMAND_{self.arms[a]}"

    def ft_channel(self, a: int) -> str:
        return f"FT_{self.arms[a]}"

    def channels(self) -> list[tuple[str, str, str]]:
        """(channel, message type, direction) of every channel."""
        out = []
        for a in range(self.num_arms):
            out += [(self.status_channel(a), "lcmt_panda_status", "station -> controller"),
                    (self.ft_channel(a), "lcmt_force_torque", "station -> controller"),
                    (self.command_channel(a), "lcmt_panda_command", "controller -> station")]
        out.append((REFERENCE_CHANNEL, "lcmt_scope", "anyone -> controller"))
        return out


def frozen(lcm_type):
    """`lcm_type` whose instances copy as themselves (a message is never changed after it is
    made or decoded): Drake copies an abstract Python value with copy.deepcopy at every
    latch and output, about 100 us for a Panda status; sharing the one object costs
    nothing. Use it for LcmSubscriberSystem / LcmPublisherSystem's lcm_type and for the
    messages a system outputs."""
    cached = _FROZEN.get(lcm_type)
    if cached is not None:
        return cached

    def decode(data):
        msg = lcm_type.decode(data)
        msg.__class__ = cls
        return msg

    cls = type(f"frozen_{lcm_type.__name__}", (lcm_type,), {
        "__slots__": (), "__deepcopy__": lambda self, memo: self,
        "__copy__": lambda self: self, "decode": staticmethod(decode)})
    _FROZEN[lcm_type] = cls
    return cls


_FROZEN = {}


def _finite(*arrays) -> bool:
    """All entries finite (a NaN or an infinity makes the sum non-finite; the sizes here are
    a few dozen numbers of a robot's magnitude, far from overflow)."""
    return all(math.isfinite(sum(a)) for a in arrays)


def check_status(msg: lcmt_panda_status) -> str:
    """Why a status message cannot be used ("" when it can): 7 joints, finite q, v, tau."""
    n = ARM_JOINTS
    if (msg.num_joints != n or len(msg.joint_position) != n or len(msg.joint_velocity) != n
            or len(msg.joint_torque) != n):
        return REFUSED_SIZE
    if not _finite(msg.joint_position, msg.joint_velocity, msg.joint_torque):
        return REFUSED_NONFINITE
    return ""


def check_command(msg: lcmt_panda_command) -> str:
    """Why a command cannot be applied ("" when it can): torque mode, 7 finite torques."""
    if msg.control_mode_expected != lcmt_panda_status.CONTROL_MODE_TORQUE:
        return REFUSED_MODE
    if msg.num_joint_torque != ARM_JOINTS or len(msg.joint_torque) != ARM_JOINTS:
        return REFUSED_SIZE
    if not _finite(msg.joint_torque):
        return REFUSED_NONFINITE
    return ""


def ft_values(msg: lcmt_force_torque) -> list:
    return [msg.fx, msg.fy, msg.fz, msg.tx, msg.ty, msg.tz]


def ft_wrench(msg: lcmt_force_torque) -> np.ndarray:
    return np.array(ft_values(msg), float)


def check_ft(msg: lcmt_force_torque) -> str:
    """Why an F/T message cannot be used ("" when it can)."""
    return "" if _finite(ft_values(msg)) else REFUSED_NONFINITE


def check_reference(msg: lcmt_scope, nv: int) -> str:
    """Why a reference message cannot be used ("" when it can): nv + 7 finite values, a
    unit quaternion (to 1e-6)."""
    if msg.size != nv + 7 or len(msg.value) != nv + 7:
        return REFUSED_SIZE
    v = np.asarray(msg.value, float)
    if not _finite(v):
        return REFUSED_NONFINITE
    if abs(np.linalg.norm(v[nv + 3:]) - 1.0) > 1e-6:
        return REFUSED_QUATERNION
    return ""


def command_message(utime: int, torque) -> lcmt_panda_command:
    """A torque-mode command: `torque` (7, N m, without gravity: the driver adds it)."""
    msg = frozen(lcmt_panda_command)()
    msg.utime = int(utime)
    msg.num_joint_position = msg.num_joint_velocity = 0
    msg.joint_position, msg.joint_velocity = [], []
    msg.num_joint_torque = len(torque)
    msg.joint_torque = np.asarray(torque, float).tolist()
    msg.control_mode_expected = lcmt_panda_status.CONTROL_MODE_TORQUE
    return msg


def ft_message(timestamp: int, wrench) -> lcmt_force_torque:
    msg = lcmt_force_torque()
    msg.timestamp = int(timestamp)
    msg.fx, msg.fy, msg.fz, msg.tx, msg.ty, msg.tz = np.asarray(wrench, float).tolist()
    return msg


def reference_message(utime: int, q_desired, pose_desired) -> lcmt_scope:
    """The reference channel's message: q* (rad) then y* [p (m); quat wxyz]."""
    v = [float(x) for x in np.concatenate([np.asarray(q_desired, float),
                                           np.asarray(pose_desired, float)])]
    msg = lcmt_scope()
    msg.utime, msg.size, msg.value = int(utime), len(v), v
    return msg


def percentile_us(samples_s, q) -> float | None:
    """The q-th percentile of durations in seconds, in microseconds (None if empty)."""
    a = np.asarray(samples_s, float)
    if a.size == 0:
        return None
    return float(np.percentile(a, q) * 1e6)


def is_nan(x) -> bool:
    return isinstance(x, float) and math.isnan(x)
