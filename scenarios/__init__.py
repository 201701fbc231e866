"""The shipped scenario files (*.yaml), a package so that an installed copy carries them
as package data (diagrams.scenario.SCENARIOS_DIR finds them through importlib.resources)."""
