"""Shared fixtures: the simulated world alone, and the controller's own plant."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from diagrams.world.plant import InitialState, add_plant, make_controller_plant, set_initial_state


@pytest.fixture(scope="module")
def world_diagram():
    builder = DiagramBuilder()
    world = add_plant(builder)
    diagram = builder.Build()
    return world, diagram


@pytest.fixture
def world_context(world_diagram):
    """(world, plant context) at the paper's initial state, bushings unstretched."""
    world, diagram = world_diagram
    context = diagram.CreateDefaultContext()
    pc = world.plant.GetMyMutableContextFromRoot(context)
    set_initial_state(world, pc, InitialState(preload_weight=False))
    return world, pc


@pytest.fixture(scope="module")
def controller_plant():
    return make_controller_plant()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
