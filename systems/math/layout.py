"""The one description of every flat buffer passed between the per-tick functions, and of
the telemetry vector the experiment logs.

A Layout is an ordered list of named fields with symbolic shapes; `bind(**dims)` gives the
BoundLayout of one grasp and robot: sizes, slices, views of a buffer, and `offsets`, the
int64 array [start_0, stop_0, start_1, ...] that compiled code receives to cut the same
views (`field(buf, offsets, k)`). Nothing recovers a size by arithmetic on a buffer length.

The field indices below are compile-time constants of the compiled functions that use them,
and numba itself checks a cached function against its own source file only. So the package
caches its kernels in a folder keyed by the content of this file and of every other kernel
source (systems/kernel_cache.py): after an edit here the next use of each kernel compiles
it afresh with the new layout (a new, empty folder; about 30 s for the whole controller),
and nothing needs deleting by hand.

Dimensions: n contacts, m constraint rows (6 per hand, 3 per finger), nv joints, pairs
contact pairs, k columns of S_perp.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True)
class BoundLayout:
    """A layout with its dimensions fixed."""

    name: str
    names: tuple
    shapes: tuple
    slices: tuple  # (start, stop) per field
    size: int
    offsets: np.ndarray

    def index(self, name: str) -> int:
        return self.names.index(name)

    def slice(self, name: str) -> slice:
        a, b = self.slices[self.names.index(name)]
        return slice(a, b)

    def view(self, buffer, name: str):
        """The field `name` of buffer, shaped."""
        k = self.names.index(name)
        a, b = self.slices[k]
        return buffer[a:b].reshape(self.shapes[k])

    def views(self, buffer) -> dict:
        """name -> shaped view of every field of buffer."""
        return {name: buffer[a:b].reshape(shape)
                for name, (a, b), shape in zip(self.names, self.slices, self.shapes)}

    def new(self) -> np.ndarray:
        return np.zeros(self.size)


class Layout:
    """Named fields with symbolic shapes, e.g. ("J", ("m", "nv"))."""

    def __init__(self, name: str, fields):
        self.name = name
        self.fields = tuple((f, tuple(s)) for f, s in fields)
        self.names = tuple(f for f, _ in self.fields)

    def __repr__(self):
        return f"Layout({self.name!r}, {list(self.names)})"

    def bind(self, **dims) -> BoundLayout:
        return _bind(self, tuple(sorted(dims.items())))

    def index(self, name: str) -> int:
        """The position of field `name` (what compiled code passes to `field`)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"layout {self.name!r} has no field {name!r}; its fields are "
                           f"{list(self.names)}") from None

    def indices(self, *names: str) -> tuple:
        """The positions of `names`, every field named exactly once: the compile-time
        constants of the functions that cut this layout (`A, B = L.indices("a", "b")`),
        derived by name so that reordering or inserting a field cannot leave one wrong."""
        if sorted(names) != sorted(self.names):
            missing = sorted(set(self.names) - set(names))
            extra = sorted(set(names) - set(self.names))
            raise KeyError(f"layout {self.name!r}: indices() must name every field once; "
                           f"missing {missing}, unknown {extra}")
        return tuple(self.index(n) for n in names)


@functools.lru_cache(maxsize=256)
def _bind(layout: Layout, dims: tuple) -> BoundLayout:
    values = dict(dims)
    shapes, slices, start = [], [], 0
    for name, shape in layout.fields:
        try:
            concrete = tuple(values[d] if isinstance(d, str) else d for d in shape)
        except KeyError as e:
            raise ValueError(f"layout {layout.name!r} field {name!r} needs dimension {e}; "
                             f"given {sorted(values)}") from None
        size = math.prod(concrete)
        shapes.append(concrete)
        slices.append((start, start + size))
        start += size
    offsets = np.array([x for ab in slices for x in ab], dtype=np.int64)
    offsets.setflags(write=False)
    return BoundLayout(layout.name, layout.names, tuple(shapes), tuple(slices), start, offsets)


@numba.njit(cache=True, inline="always")
def field(buf, offsets, k):
    """Field k of a flat buffer (1-D; the caller reshapes)."""
    return buf[offsets[2 * k]:offsets[2 * k + 1]]


# The arm kinematics of one tick (systems/arm_kinematics.py, eqs. 5 and 16).
ARM_KINEMATICS = Layout("arm kinematics", [
    ("p_contacts", ("n", 3)), ("R_contacts", ("n", 3, 3)), ("J", ("m", "nv")),
    ("Jdot_v", ("m",)), ("M", ("nv", "nv")), ("c", ("nv",)), ("q", ("nv",)), ("v", ("nv",))])
KIN_P, KIN_R, KIN_J, KIN_JDV, KIN_M, KIN_C, KIN_Q, KIN_V = ARM_KINEMATICS.indices(
    "p_contacts", "R_contacts", "J", "Jdot_v", "M", "c", "q", "v")

# The grasp estimate (systems/object_state_estimator.py, eq. 19).
# p_NO and the quaternion side by side: the estimated pose [p; q] is one slice.
GRASP_ESTIMATE = Layout("grasp estimate", [
    ("R_NO", (3, 3)), ("p_NO", (3,)), ("quaternion", (4,)), ("ydot", (6,)), ("r", ("n", 3)),
    ("G", ("m", 6)), ("v_rel", ("n", 3)), ("w_rel", ("n", 3))])
EST_R, EST_P, EST_QUAT, EST_YDOT, EST_r, EST_G, EST_VREL, EST_WREL = GRASP_ESTIMATE.indices(
    "R_NO", "p_NO", "quaternion", "ydot", "r", "G", "v_rel", "w_rel")

# The squeeze command (systems/interaction_force_pi.py, eq. 15).
SQUEEZE_COMMAND = Layout("squeeze command", [
    ("f_ij", ("pairs",)), ("a_rel", ("n", 3)), ("alpha_rel", ("n", 3)),
    ("c", ("other_used",))])  # c: the other internal components, when the basis is used
SQ_F, SQ_A, SQ_ALPHA, SQ_C = SQUEEZE_COMMAND.indices("f_ij", "a_rel", "alpha_rel", "c")

# The control law's outputs (systems/closed_chain_impedance_controller.py, eqs. 20-22).
CONTROL_OUTPUT = Layout("control output", [
    ("tau", ("nv",)), ("qdd", ("nv",)), ("ydd", (6,)), ("dy", (6,)), ("saturated", (1,))])
CTRL_TAU, CTRL_QDD, CTRL_YDD, CTRL_DY, CTRL_SAT = CONTROL_OUTPUT.indices(
    "tau", "qdd", "ydd", "dy", "saturated")

# What the experiment logs from the controller side, in log.npz's names: the controller's
# telemetry outputs. The fault monitor's two fields have size 0 without a monitor
# (monitored = 0): a controller then has no such outputs.
TELEMETRY = Layout("telemetry", [
    ("hand_wrench_measured", ("m",)), ("object_pose_estimated", (7,)),
    ("object_velocity_estimated", (6,)), ("interaction_force_measured", ("pairs",)),
    ("object_external_wrench_estimated", (6,)), ("joint_torque_commanded", ("nv",)),
    ("torque_saturated", (1,)), ("contact_positions", ("n", 3)),
    ("sensor_fault_status", ("monitored", "n")), ("sensor_fault_action", ("monitored",))])


class LayoutData:
    """A signal passed between systems as one flat buffer in a Layout, with its fields as
    attributes (shaped views, made on first access: making them all every tick costs more
    than the math). Built from a buffer (`wrap`, what the systems do) or from its fields
    (positional in layout order, or by name; tests): missing fields are zero, and
    `complete_fields` may fill derived ones."""

    LAYOUT: Layout = None
    POSITIONAL: tuple = ()  # the order of positional construction (default: the layout's)

    def __init__(self, *values, **named):
        fields = dict(zip(self.POSITIONAL or self.LAYOUT.names, values))
        fields.update(named)
        fields = {k: np.asarray(v, float) for k, v in fields.items() if v is not None}
        bound = self.LAYOUT.bind(**self.dims_of(fields))
        buffer = bound.new()
        for name, value in fields.items():
            bound.view(buffer, name)[...] = value
        self._init(buffer, bound)
        self.complete_fields(fields)

    @classmethod
    def wrap(cls, buffer, bound: BoundLayout):
        obj = cls.__new__(cls)
        obj._init(buffer, bound)
        return obj

    def _init(self, buffer, bound):
        self.__dict__["buffer"] = buffer
        self.__dict__["layout"] = bound

    @staticmethod
    def dims_of(fields: dict) -> dict:
        raise NotImplementedError

    def complete_fields(self, given: dict):
        """Fills fields derivable from the given ones (default: none)."""

    def __getattr__(self, name):
        layout = self.__dict__.get("layout")
        if layout is not None and name in layout.names:
            view = layout.view(self.__dict__["buffer"], name)
            self.__dict__[name] = view
            return view
        raise AttributeError(name)

    def __repr__(self):
        return f"{type(self).__name__}({', '.join(self.LAYOUT.names)})"
