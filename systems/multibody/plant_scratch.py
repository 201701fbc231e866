"""A scratch plant context held in a cache entry  (the pattern of Drake's JointStiffnessController), for the systems that
evaluate MultibodyPlant quantities at a state read from one of their input ports.

The pattern of Drake's JointStiffnessController (systems/controllers/
joint_stiffness_controller.cc): the cache entry's value is a context of the plant, created
once per system context from the plant's defaults; its calc sets that context's positions
and velocities from the input port, and its prerequisite is the port's ticket, so the state
is set once per new input and every Eval after that returns the same context. Never a
member context (not thread-safe: https://github.com/RobotLocomotion/drake/issues/13131),
never a context created in a calc.
"""

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ValueProducer

from systems.faults import check_finite


class PlantScratch:
    """A context of `plant` at the state [q; v] on `state_input`.

    `Eval(context)` returns it (computed if the input changed); a calc that reads it lists
    `ticket()` (the cache entry's) among its prerequisites. The state is checked finite
    first (Drake's own check would end the process), naming it `signal_name`."""

    def __init__(self, system, plant, state_input, signal_name):
        self._plant, self._input, self._name = plant, state_input, signal_name
        self._entry = system.DeclareCacheEntry(
            f"{plant.get_name()} context at the {signal_name}",
            ValueProducer(allocate=lambda: AbstractValue.Make(plant.CreateDefaultContext()),
                          calc=self._calc),
            {state_input.ticket()})

    def _calc(self, context, value):
        x = check_finite(self._name, context, self._input.Eval(context))
        self._plant.SetPositionsAndVelocities(value.get_mutable_value(), x)

    def ticket(self):
        """The cache entry's ticket (it depends on the state input only)."""
        return self._entry.ticket()

    def Eval(self, context):
        """The plant context at the state on the input port."""
        return self._entry.Eval(context)


def declare_plant_scratch(system, plant, state_input, signal_name) -> PlantScratch:
    """Declares a PlantScratch cache entry on `system` (call from its constructor)."""
    return PlantScratch(system, plant, state_input, signal_name)
