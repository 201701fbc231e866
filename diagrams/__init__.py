"""The experiment around the controller, in five floors whose imports run one way:

    apps/        running and writing a scenario, the command line, live view, sweep, ...
    results/     summary.json, the figures, the drawings (from a run's logs)
    experiment/  the controller from the scenario, wired to the simulated robot
    world/       the simulated world: plant, robot, object, environment, sensors; checks
    scenario/    the scenario schema: every field declared once; loading

with systems/ (the controller's LeafSystems and compiled math) below them all, files.py
(atomic file writes) beside the bottom floor, and wire/ (the controller on the robot's
LCM wire) among the applications.

Before these floors, diagrams/ was one flat package: its modules' old import paths keep
working (`MOVED` below). Those the README, the notebook and users' scripts import
(`diagrams.experiment`, `diagrams.scenario`, which are packages now, and `diagrams.run`,
`diagrams.metrics`, `diagrams.validation`) stay without a warning; the others work with a
DeprecationWarning naming their new place, and will be removed.
"""

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

# The old module (diagrams.<name>) -> where it lives now.
MOVED = {
    "options": "diagrams.scenario.options", "schema_fields": "diagrams.scenario.reference",
    "robot_description": "diagrams.scenario.robot_description",
    "environment_fields": "diagrams.scenario.environment_fields",
    "plant_fields": "diagrams.scenario.plant_fields",
    "plant": "diagrams.world.plant", "robot": "diagrams.world.robot",
    "environment": "diagrams.world.environment", "model_files": "diagrams.world.model_files",
    "mesh_conversion": "diagrams.world.mesh_conversion",
    "simulated_robot": "diagrams.world.simulated_robot",
    "validation": "diagrams.world.validation",
    "controller": "diagrams.experiment.controller",
    "metrics": "diagrams.results.metrics", "contact_metrics": "diagrams.results.contact_metrics",
    "response": "diagrams.results.response", "figures": "diagrams.results.figures",
    "figures_paper": "diagrams.results.figures_paper",
    "figures_beyond": "diagrams.results.figures_beyond",
    "diagram_graph": "diagrams.results.diagram_graph", "view": "diagrams.results.view",
    "cli": "diagrams.apps.cli", "run": "diagrams.apps.run", "live": "diagrams.apps.live",
    "report": "diagrams.apps.report", "sweep": "diagrams.apps.sweep",
    "kinematics_search": "diagrams.apps.kinematics_search",
    "kinematics_runs": "diagrams.apps.kinematics_runs", "tick_probe": "diagrams.apps.tick_probe",
}
# Old paths of the public API: no warning.
PUBLIC = frozenset({"run", "metrics", "validation"})


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports an old path as the module at its new place (the same module object, so a
    monkeypatch through either name is seen through both)."""

    def __init__(self):
        self._specs = {}

    def find_spec(self, fullname, path=None, target=None):
        package, _, name = fullname.rpartition(".")
        if package == __name__ and name in MOVED:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        name = spec.name.rpartition(".")[2]
        if name not in PUBLIC:
            warnings.warn(f"{spec.name} moved to {MOVED[name]}: import it from there (the "
                          "old path will be removed)", DeprecationWarning, stacklevel=3)
        module = importlib.import_module(MOVED[name])
        self._specs[module.__name__] = module.__spec__
        return module

    def exec_module(self, module):
        # importlib set the alias's spec on the module: give it back its own.
        module.__spec__ = self._specs.get(module.__name__, module.__spec__)


# After the ordinary finders, so that a real module of the old name would win.
sys.meta_path.append(_MovedModules())
