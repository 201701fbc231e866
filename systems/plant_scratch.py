"""A scratch plant context held in a cache entry (STYLE pattern 3), shared by the systems
that evaluate MultibodyPlant quantities at a state read from an input port."""

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ValueProducer

from systems.faults import check_finite


class PlantScratch:
    """A context of `plant` per system context (never a member context), stored in a cache
    entry that is allocated once and never recomputed; Eval sets its positions and
    velocities from the input port (checked finite first, named `signal_name`) and returns
    it. Setting the state in Eval rather than in the cache entry's calc saves one Python
    callback per evaluation (several microseconds a tick); a system's calcs that read the
    scratch list `ticket()`, the input's ticket, as their prerequisite."""

    def __init__(self, system, plant, state_input, signal_name):
        self._plant, self._input, self._name = plant, state_input, signal_name
        self._entry = system.DeclareCacheEntry(
            f"{plant.get_name()} context at the {signal_name}",
            ValueProducer(allocate=lambda: AbstractValue.Make(plant.CreateDefaultContext()),
                          calc=lambda context, value: None),
            {system.nothing_ticket()})

    def ticket(self):
        return self._input.ticket()

    def Eval(self, context):
        x = check_finite(self._name, context, self._input.Eval(context))
        plant_context = self._entry.Eval(context)
        self._plant.SetPositionsAndVelocities(plant_context, x)
        return plant_context


def declare_plant_scratch(system, plant, state_input, signal_name) -> PlantScratch:
    return PlantScratch(system, plant, state_input, signal_name)
