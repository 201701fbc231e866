"""The project's LeafSystem base: a Python LeafSystem without witness functions that the
Simulator does not call into Python for after every step.

Drake's Simulator asks every system for its witness functions after each unrestricted
update (a MultibodyPlant with sampled output ports makes one every step). For a system
written in Python that query goes through pydrake's trampoline: it takes the GIL and asks
pybind11 whether the Python class overrides ``DoGetWitnessFunctions``. pybind11 remembers a
"not overridden" answer only when the attribute it finds is a C++ function; when there is
no such attribute at all (pydrake binds none) it repeats the failed attribute lookup, with
its exception, on every call: about 3.5 us a system a step here, 1 to 3% of the fused
stack's step for each Python system in the diagram (docs/performance.md, "Witness query").

`WitnessFreeLeafSystem` gives its subclasses a C++ function under that name, so pybind11's
first lookup is remembered and the query stays in C++ from then on, where Drake's base
implementation reports no witness functions, which is what these systems have. A subclass
that does define ``DoGetWitnessFunctions`` in Python shadows the marker and is called as
with a plain LeafSystem (tests/test_leaf_system.py checks both).
"""

from pydrake.systems.framework import LeafSystem


class WitnessFreeLeafSystem(LeafSystem):
    """A LeafSystem whose witness functions are Drake's default (none), answered in C++."""

    # Any C++ (builtin) function serves: pybind11 only tests that the attribute is one, and
    # never calls it; it then dispatches to LeafSystem's own C++ DoGetWitnessFunctions.
    DoGetWitnessFunctions = len
