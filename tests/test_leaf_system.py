"""systems.leaf_system.WitnessFreeLeafSystem: the Simulator's witness query of a Python system
answered in C++ after the first step, a Python witness function still honoured, and every
project system built on it."""

import importlib
import pkgutil

import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    DiagramBuilder, LeafSystem, PublishEvent, WitnessFunctionDirection)

import diagrams
import systems
from systems.leaf_system import WitnessFreeLeafSystem

STEPS = 25


def _counting(base):
    """A do-nothing system of `base` that counts Python lookups of the witness override."""

    class Counting(base):
        lookups = 0

        def __init__(self):
            super().__init__()
            self.DeclareVectorOutputPort("y", 1, lambda context, output: None)

        def __getattribute__(self, name):
            if name == "DoGetWitnessFunctions":
                type(self).lookups += 1
            return super().__getattribute__(name)

    return Counting


def _simulate_with(system, steps=STEPS, time_step=1e-3):
    """`system` beside a discrete MultibodyPlant (sampled output ports: one unrestricted
    update a step, after which the Simulator re-queries every system's witnesses)."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step)
    plant.AddRigidBody("ball", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
    plant.Finalize()
    builder.AddSystem(system)
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    simulator.AdvanceTo(steps * time_step)
    return simulator


def test_plain_python_system_is_asked_for_its_witnesses_every_step():
    # The cost this base removes: without it, pybind11 looks the override up in Python
    # on every query (the reference behaviour this test pins, so that the next one means
    # something).
    plain = _counting(LeafSystem)()
    _simulate_with(plain)
    assert plain.lookups >= STEPS


def test_witness_free_system_is_asked_once():
    free = _counting(WitnessFreeLeafSystem)()
    simulator = _simulate_with(free)
    assert free.lookups <= 1
    assert free.GetWitnessFunctions(free.GetMyContextFromRoot(simulator.get_context())) == []


def test_a_python_witness_function_still_triggers():
    """A subclass that defines DoGetWitnessFunctions shadows the marker: x' = -1 from 1
    crosses 0 at t = 1, where its witness's publish event must fire once."""

    class Falling(WitnessFreeLeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareContinuousState(1)
            self.crossings = []
            self.witness = self.MakeWitnessFunction(
                "x crosses 0", WitnessFunctionDirection.kPositiveThenNonPositive,
                lambda context: context.get_continuous_state_vector()[0],
                PublishEvent(lambda context, event: self.crossings.append(context.get_time())))

        def DoCalcTimeDerivatives(self, context, derivatives):
            derivatives.get_mutable_vector().SetAtIndex(0, -1.0)

        def DoGetWitnessFunctions(self, context):
            return [self.witness]

    falling = Falling()
    simulator = Simulator(falling)
    simulator.get_mutable_context().SetContinuousState([1.0])
    simulator.get_mutable_context().SetAccuracy(1e-8)
    simulator.AdvanceTo(2.0)
    assert len(falling.crossings) == 1
    assert falling.crossings[0] == pytest.approx(1.0, abs=1e-6)
    assert simulator.get_context().get_continuous_state_vector()[0] == pytest.approx(-1.0)


def _leaf_system_classes():
    for package in (systems, diagrams):
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            importlib.import_module(info.name)
    found, todo = [], [LeafSystem]
    while todo:
        cls = todo.pop()
        for sub in cls.__subclasses__():
            todo.append(sub)
            if sub.__module__.split(".")[0] in ("systems", "diagrams"):
                found.append(sub)
    return found


def test_every_project_system_is_witness_free():
    classes = _leaf_system_classes()
    assert len(classes) >= 15, [c.__qualname__ for c in classes]
    plain = [f"{c.__module__}.{c.__qualname__}" for c in classes
             if not issubclass(c, WitnessFreeLeafSystem) and c is not WitnessFreeLeafSystem]
    assert plain == [], f"LeafSystems not built on WitnessFreeLeafSystem: {plain}"
    assert all(c.DoGetWitnessFunctions is len for c in classes)
