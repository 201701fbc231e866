"""A scratch plant context in a cache entry (STYLE pattern 3), shared by the systems that
evaluate MultibodyPlant quantities at a state read from an input port."""

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ValueProducer

from systems.faults import check_finite


def declare_plant_scratch(system, plant, state_input, signal_name):
    """Declares on `system` a cache entry holding a context of `plant` whose positions and
    velocities are those on `state_input` (checked finite, named `signal_name`, before Drake
    sees them). Never a member context: each system context gets its own."""

    def calc(context, value):
        x = check_finite(signal_name, context, state_input.Eval(context))
        plant.SetPositionsAndVelocities(value.get_mutable_value(), x)

    return system.DeclareCacheEntry(
        f"{plant.get_name()} context at the {signal_name}",
        ValueProducer(allocate=lambda: AbstractValue.Make(plant.CreateDefaultContext()),
                      calc=calc),
        {state_input.ticket()})
