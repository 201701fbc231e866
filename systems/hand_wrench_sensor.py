"""HandWrenchSensor: the wrench each hand (or fingertip) applies on the object, as a
force/torque sensor at the contact would report it.

For contact i this is f_i (force, N) and, for a hand, t_i (moment about the hand's contact
point A_i, N m), both expressed in the ground frame N: the entries of f in eqs. (14), (17),
(18). They are the bushing's own force, not a re-derivation of the bushing law:
Drake's LinearBushingRollPitchYaw::CalcBushingSpatialForceOnFrameA gives F_A_A, the wrench
on the hand-side frame A about Ao expressed in A; the object feels minus that about the same
point (the bushing's two forces act at one point), rotated to N.

Optional measurement errors, off by default: a constant bias and white Gaussian noise, the
noise drawn once per sensor tick k = round(t / period) from a generator seeded by
(seed, k), so a run is reproducible and the noise needs no state; and a first-order
low-pass filter with cutoff f_c, y_k = y_{k-1} + a (f_k - y_{k-1}), a = 1 - exp(-2 pi f_c h),
whose state y lives in the Context (initialised to the first sample).

Ordering: the paper's, [f_1; t_1; f_2; t_2] for hands, [f_1; f_2; f_3] for fingers.

Two implementations of the bushing law, chosen by `backend` (the scenario's
`bushing_model` field):
- "compiled": systems/multibody/bushing_law.py, from the plant state alone (needs
  `robot_plant`, a robot-only plant built from the same files as the world's robot); a
  world it cannot model is refused with UnsupportedPlant, a sample outside its range
  (relative rotation near pi, pitch near +-90 deg) raises BushingOutOfRange naming the
  bushing: never a silent switch to Drake;
- "drake": Drake's CalcBushingSpatialForceOnFrameA on a scratch plant context held in a
  cache entry  (the pattern of Drake's JointStiffnessController).
tests/test_multibody.py checks that both give the same outputs.

Parameters: both backends use the bushing constants (stiffness, damping) of the plant's
DEFAULT parameters, read when the system is built (the "drake" one's scratch context is
created from the defaults). `check_plant_parameters(plant_context)` refuses a simulation
context whose bushing constants differ.

Ports:
- input  ``plant_state``: the simulated plant's full state [q; v].
- output ``hand_wrench_measured``: f, 6 per hand, 3 per finger (N, N m, frame N).
"""


from dataclasses import dataclass

import numpy as np

from systems.leaf_system import WitnessFreeLeafSystem
from systems.declared import Range, Shape, spec
from systems.closed_chain import hand_flags, num_constraints, stack_contacts
from systems.faults import check_finite
from systems.multibody import check_backend
from systems.multibody.bushing_law import (
    BushingOutOfRange,
    CompiledBushingLaw,
    bushing_name,
    check_bushing_constants,
    default_constants,
)
from systems.multibody.drake_reference import bushing_wrenches_on_object
from systems.multibody.plant_scratch import declare_plant_scratch

@dataclass
class SensorNoise:
    """Force/torque sensor errors (per axis, frame N)."""

    force_std_N: float = spec(default=0.0, unit="N", bound=Range(0.0),
                              doc="white noise (standard deviation) on the measured forces")
    torque_std_N_m: float = spec(default=0.0, unit="N m", bound=Range(0.0),
                                 doc="white noise on the measured torques")
    force_bias_N: list[float] = spec(default_factory=lambda: [0.0, 0.0, 0.0], unit="N",
                                     bound=Shape(3), doc="constant bias of the forces")
    torque_bias_N_m: list[float] = spec(default_factory=lambda: [0.0, 0.0, 0.0], unit="N m",
                                        bound=Shape(3), doc="constant bias of the torques")
    wrench_filter_cutoff_hz: float = spec(
        default=0.0, unit="Hz", bound=Range(0.0),
        doc="cutoff of a first-order low-pass on the measured wrenches (0: no filter; "
            "below the Nyquist rate controller_rate_hz / 2)")
    joint_velocity_std_rad_per_s: float = spec(
        default=0.0, unit="rad/s", bound=Range(0.0),
        doc="white noise on the measured joint velocities")
    seed: int = spec(default=0, unit="1", bound=Range(0, integer=True),
                     doc="the seed of all sensor noise")

    @property
    def enabled(self) -> bool:
        """Noise or bias on the wrenches (the filter and joint noise are separate)."""
        return bool(self.force_std_N or self.torque_std_N_m or np.any(self.force_bias_N)
                    or np.any(self.torque_bias_N_m))


class HandWrenchSensor(WitnessFreeLeafSystem):
    """The wrench each bushing applies on the object, with optional sensor errors (module
    docstring).

    plant: the simulated MultibodyPlant; bushings: its LinearBushingRollPitchYaw elements,
    one per contact (frame A on the robot, frame C on the object); contact_types: "hand" or
    "finger" each; noise: SensorNoise; period_s: the sensor tick (noise and filter);
    robot_plant: a robot-only plant from the same files (needed by "compiled"); backend:
    "compiled" or "drake". The bushing constants are the plant's defaults, read here.
    `bushing_law` is the CompiledBushingLaw (None for "drake")."""

    def __init__(self, plant, bushings, contact_types, noise: SensorNoise | None = None,
                 period_s: float = 5e-4, robot_plant=None, backend: str = "compiled"):
        super().__init__()
        self.backend = check_backend(backend, "HandWrenchSensor")
        if len(bushings) != len(contact_types):
            raise ValueError(f"{len(bushings)} bushings for {len(contact_types)} contacts")
        self._plant = plant
        self._bushings = list(bushings)
        self._types = tuple(contact_types)
        self._noise = noise or SensorNoise()
        self._noisy = self._noise.enabled
        self._period = period_s
        self._m = num_constraints(self._types)
        self._hands = hand_flags(self._types)
        self.bushing_names = tuple(bushing_name(i, b) for i, b in enumerate(self._bushings))
        self.bushing_law = (CompiledBushingLaw.from_world(plant, self._bushings, robot_plant,
                                                          self._hands)
                            if self.backend == "compiled" else None)
        self._constants = np.array([default_constants(b) for b in self._bushings])
        self._bias = self._stacked(self._noise.force_bias_N, self._noise.torque_bias_N_m)
        self._std = self._stacked([self._noise.force_std_N] * 3,
                                  [self._noise.torque_std_N_m] * 3)
        self.plant_state_input = self.DeclareVectorInputPort(
            "plant_state", plant.num_multibody_states())
        self._scratch = None
        reads = {self.plant_state_input.ticket()}
        if self.backend == "drake":
            self._scratch = declare_plant_scratch(self, plant, self.plant_state_input,
                                                  "plant_state")
            reads = {self._scratch.ticket()}
        # Only noise depends on time; without it the output must not, or every sample
        # would be computed twice (once when the loggers publish after the plant's
        # update, again when the clock advances to the next step).
        if self._noisy:
            reads.add(self.time_ticket())
        self._filter = None
        if self._noise.wrench_filter_cutoff_hz > 0:
            self._alpha = 1.0 - np.exp(-2 * np.pi * self._noise.wrench_filter_cutoff_hz * period_s)
            self._filter = self.DeclareDiscreteState(self._m)
            self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update_filter)
            self.DeclareInitializationDiscreteUpdateEvent(self._init_filter)
            reads.add(self.xd_ticket())
        self._plain = (self.bushing_law is not None and not self._noisy
                       and self._filter is None)
        self._kin_scratch = (None if self.bushing_law is None
                             else self.bushing_law.tree.new_buffer())
        self.hand_wrench_output = self.DeclareVectorOutputPort(
            "hand_wrench_measured", self._m, self._calc_wrench, prerequisites_of_calc=reads)

    def check_plant_parameters(self, plant_context):
        """Raises ValueError naming the bushing and the constant if a bushing's stiffness
        or damping in plant_context (a context of the simulated plant) differs from the
        value this sensor uses (the plant's default when the sensor was built)."""
        check_bushing_constants(self._bushings, self._constants, plant_context,
                                "HandWrenchSensor")

    def _stacked(self, lin, ang):
        n = len(self._types)
        return stack_contacts(np.tile(lin, (n, 1)), np.tile(ang, (n, 1)), self._types)

    def true_wrench(self, plant_context) -> np.ndarray:
        """The noiseless wrenches from Drake's bushing calls at plant_context (a context of
        the simulated plant), whatever the backend."""
        return bushing_wrenches_on_object(self._bushings, self._hands, plant_context)

    @property
    def filtered(self) -> bool:
        return self._filter is not None

    @property
    def time_dependent(self) -> bool:
        return self._noisy

    def raw_at(self, x, time, plant_context_at_x) -> np.ndarray:
        """The sensor reading (true wrench plus bias and noise, unfiltered) at `time`, from
        the plant state x: the compiled bushing law ("compiled"; BushingOutOfRange if it
        cannot take the sample), or Drake's calls on plant_context_at_x() ("drake"; a
        callable, so the scratch context is only evaluated when needed)."""
        if self.bushing_law is None:
            return self._with_noise(self.true_wrench(plant_context_at_x()), time)
        try:
            f = self.bushing_law.wrenches(x)
        except BushingOutOfRange as e:
            raise BushingOutOfRange(e.bushing, e.code, time) from None
        return self._with_noise(f, time)

    def _with_noise(self, f, time):
        if self._noisy:
            tick = int(round(time / self._period))
            rng = np.random.default_rng((int(self._noise.seed), tick))
            f = f + self._bias + self._std * rng.standard_normal(self._m)
        return f

    def filter_step(self, y, raw) -> np.ndarray:
        """One step of the low-pass filter from its state y."""
        return y + self._alpha * (raw - y)

    def _raw(self, context):
        if self._scratch is not None:  # its calc checks the state finite
            return self.raw_at(None, context.get_time(), lambda: self._scratch.Eval(context))
        x = check_finite("plant_state", context, self.plant_state_input.Eval(context))
        return self.raw_at(x, context.get_time(), None)

    def _filtered(self, context):
        return self.filter_step(context.get_discrete_state(self._filter).value(),
                                self._raw(context))

    def _calc_wrench(self, context, output):
        if self._plain:
            # The compiled law with no noise and no filter, straight into the output (it
            # runs every plant step): the checks run only when the kernel found the
            # wrench not finite, and name the input.
            x = self.plant_state_input.Eval(context)
            f = output.get_mutable_value()
            try:
                finite = self.bushing_law.wrenches_into(x, f, self._kin_scratch)
            except BushingOutOfRange as e:
                check_finite("plant_state", context, x)  # a NaN state is named as such
                raise BushingOutOfRange(e.bushing, e.code, context.get_time()) from None
            if not finite:
                check_finite("plant_state", context, x)
                check_finite("hand_wrench_measured", context, f)
            return
        f = self._raw(context) if self._filter is None else self._filtered(context)
        output.SetFromVector(check_finite("hand_wrench_measured", context, f))

    def _update_filter(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._filter).SetFromVector(self._filtered(context))

    def _init_filter(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._filter).SetFromVector(self._raw(context))
