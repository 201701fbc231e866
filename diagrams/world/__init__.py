"""Building the simulated world of a scenario: the plant with the robot (model files,
converted meshes), the object, the bushings and the environment (plant.py, robot.py,
model_files.py, mesh_conversion.py, environment.py); the simulated robot with its sensors,
the world side of the controller's boundary (simulated_robot.py); and the checks of a
scenario against the world it builds (validation.py: `validate`, `load_runs`).

The public API:
"""

from diagrams.world.plant import WorldHandles, add_plant, make_controller_plant
from diagrams.world.simulated_robot import SimulatedRobot, add_simulated_robot
from diagrams.world.validation import ScenarioError, load_runs, validate

__all__ = ["ScenarioError", "SimulatedRobot", "WorldHandles", "add_plant",
           "add_simulated_robot", "load_runs", "make_controller_plant", "validate"]
