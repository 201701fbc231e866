"""The scenario schema: one dataclass describes a run (`Scenario`, diagrams/scenario/fields.py)
with every field's meaning, unit, default and bound declared beside it (systems/declared.py);
its string options (options.py), the robot description, environment and plant fields it
holds, the field reference generated from them (reference.py), and loading from YAML.
Imports nothing of the rest of diagrams/ (the bottom floor, above systems/).

The public API, importable from here as before the package existed:
"""

from diagrams.scenario.environment_fields import Environment, EnvironmentBody
from diagrams.scenario.fields import (
    SCENARIOS_DIR,
    SCENARIOS_FILE,
    ExternalWrench,
    Gains,
    InternalWrenchGains,
    ObjectReferenceStep,
    OutputOptions,
    Scenario,
    SensorFault,
    SensorNoise,
    as_matrix,
    load_scenario,
    load_scenario_text,
    resolved_scenario_yaml,
    robot_of,
    scenario_names,
    shipped_scenario_files,
)
from diagrams.scenario.plant_fields import BushingParams, InitialState
from diagrams.scenario.robot_description import (
    SHIPPED,
    ContactPoint,
    ModelFile,
    ObjectModel,
    RobotDescription,
    shipped_description,
)

__all__ = ["SCENARIOS_DIR", "SCENARIOS_FILE", "BushingParams", "ContactPoint", "Environment",
           "EnvironmentBody", "ExternalWrench", "Gains", "InitialState", "InternalWrenchGains",
           "ModelFile", "ObjectModel", "ObjectReferenceStep", "OutputOptions",
           "RobotDescription", "SHIPPED", "Scenario", "SensorFault", "SensorNoise",
           "as_matrix", "load_scenario", "load_scenario_text", "resolved_scenario_yaml",
           "robot_of", "scenario_names", "shipped_description", "shipped_scenario_files"]
