"""Multibody quantities the controller and the sensor need, each behind one interface with
two implementations: the compiled form (numba) and Drake's own calls.

- tree_kinematics: contact poses, J and Jdot v (eq. 5), M and c (eq. 16) of a tree of 1-DOF
  joints, compiled (`CompiledTreeKinematics`, `tree_kinematics_packed`);
- bushing_law: the grasp bushings' wrenches on the object, Drake's LinearBushingRollPitchYaw
  law compiled (`CompiledBushingLaw`, `bushing_wrenches_kernel`);
- drake_reference: the same quantities from Drake's own calls (the "drake" backend, and the
  oracle of tests/test_multibody.py);
- plant_scratch: a plant context held in a cache entry, set from an input port (the
  pattern of Drake's JointStiffnessController), for the systems that call Drake.

A system picks its implementation by an explicit `backend` ("compiled" or "drake", the
scenario's `kinematics` and `bushing_model` fields); a plant the compiled form cannot model
is refused with `UnsupportedPlant`, never silently handed to Drake.

This module imports nothing, so that error classes stay at the bottom of the import graph.
"""

BACKENDS = ("compiled", "drake")


class UnsupportedPlant(ValueError):
    """The compiled form of a multibody computation cannot model this plant.

    `reason` says what it met; the message also names the scenario field that selects
    Drake's own calls instead."""

    def __init__(self, what: str, reason: str, scenario_field: str):
        super().__init__(f"the {what} cannot model this plant: {reason}; use backend "
                         f"'drake' (scenario field `{scenario_field}: drake`)")
        self.what, self.reason, self.scenario_field = what, reason, scenario_field


def check_backend(backend: str, system: str) -> str:
    """backend if it is one of BACKENDS; ValueError naming it and the allowed ones."""
    if backend not in BACKENDS:
        raise ValueError(f"{system}: unknown backend {backend!r}; expected one of "
                         f"{list(BACKENDS)}")
    return backend
