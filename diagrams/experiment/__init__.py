"""Wiring the experiment: the controller from the scenario (controller.py:
`controller_config`, the one translation of scenario fields into a ControllerConfig, and
`add_controller`), connected to the simulated robot, the references, the loggers and
Meshcat (build.py: `add_experiment`, `build_diagram`).

The public API, importable from here as before the package existed:
"""

from diagrams.experiment.build import (
    FIRST_COMPILE_S,
    LOGGED_SIGNALS,
    SPLICE_POINTS,
    Experiment,
    SlicedLogger,
    add_experiment,
    build_diagram,
    connect_references,
    impedance_gains,
    kernel_cache_is_cold,
    object_grasp_model,
    pose_ramp,
)
from diagrams.experiment.controller import add_controller, controller_config

__all__ = ["FIRST_COMPILE_S", "LOGGED_SIGNALS", "SPLICE_POINTS", "Experiment", "SlicedLogger",
           "add_controller", "add_experiment", "build_diagram", "connect_references",
           "controller_config", "impedance_gains", "kernel_cache_is_cold",
           "object_grasp_model", "pose_ramp"]
