"""The open composition API (docs/use-from-python.md): add_experiment into a caller's
builder, its ports and loggers, Experiment.initialize from the root context, and the
page's examples."""

import contextlib
import dataclasses
import io
import pathlib
import re

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from diagrams.experiment.build import Experiment, add_experiment, build_diagram
from diagrams.apps.run import collect_log
from diagrams.scenario.fields import load_scenario
from diagrams.world.validation import load_runs

USE_FROM_PYTHON = pathlib.Path(__file__).resolve().parent.parent / "docs" / "use-from-python.md"
DERIVED = {"t", "internal_wrench_other"}  # log.npz keys that are not logged ports
DURATION = 0.02


def readme_example(k: int = 0) -> str:
    """The k-th ```python block of the page "Use from Python" (docs/use-from-python.md)."""
    blocks = re.findall(r"```python\n(.*?)```", USE_FROM_PYTHON.read_text(), flags=re.S)
    assert len(blocks) > k, "docs/use-from-python.md lacks its python blocks"
    return blocks[k]


def test_readme_example_runs():
    code = readme_example()
    for word in ["add_experiment", "exp.ports", "LeafSystem", "exp.initialize",
                 "Simulator", "AdvanceTo(0.2)"]:
        assert word in code
    out = io.StringIO()
    namespace = {"__name__": "readme_example"}
    with contextlib.redirect_stdout(out):
        exec(compile(code, f"{USE_FROM_PYTHON}", "exec"), namespace)
    printed = out.getvalue()
    assert re.search(r"f12 = \d+\.\d\d N at 0\.2 s; outside 20 \+- 2 N on \d+ of \d+ ticks",
                     printed), printed
    # the user's monitor saw the squeeze that the experiment logged
    context = namespace["context"]
    f12 = namespace["exp"].loggers["interaction_force_measured"].FindLog(context).data()[0]
    outside = namespace["monitor_log"].FindLog(context).data()[0]
    np.testing.assert_array_equal(outside, (np.abs(f12 - 20.0) > 2.0).astype(float))
    assert 0 < outside.sum() < len(outside)  # f12 rises from 0 and settles by 0.2 s


def test_readme_splice_example_removes_the_bias():
    """The splice example of "Use from Python": a user's calibration between the biased F/T sensors
    and the controller gives the run of unbiased sensors (the same trajectory to rounding),
    and the controller received the calibrated readings."""
    from diagrams.experiment.build import build_diagram

    code = readme_example(1)
    assert "splices=" in code
    namespace = {"__name__": "readme_splice_example"}
    with contextlib.redirect_stdout(io.StringIO()):
        exec(compile(code, f"{USE_FROM_PYTHON} (splice)", "exec"), namespace)
    exp, context = namespace["exp"], namespace["context"]
    clean = build_diagram(namespace["scenario"])
    sim = Simulator(clean.diagram)
    ctx = sim.get_mutable_context()
    clean.initialize(ctx)
    sim.AdvanceTo(0.2)
    for key in ("hand_wrench_measured", "joint_torque_commanded", "arm_state"):
        a = exp.loggers[key].FindLog(context).data()
        b = clean.loggers[key].FindLog(ctx).data()
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * max(1.0, np.abs(b).max()),
                                   err_msg=key)
    # and the sensor itself did report the bias: the splice removed it
    raw = exp.systems["hand_wrench_sensor"].hand_wrench_output.Eval(
        exp.systems["hand_wrench_sensor"].GetMyContextFromRoot(context))
    calibrated = exp.controller.hand_wrench_input.Eval(exp.controller.GetMyContextFromRoot(context))
    np.testing.assert_allclose(raw[:3] - calibrated[:3], [1.5, -0.5, 0.2], atol=1e-9)


def test_splices_refuse_a_system_of_the_wrong_size():
    from pydrake.systems.primitives import PassThrough as DrakePassThrough

    _, scenario = load_runs(names=["paper_position_only"])[0]
    with pytest.raises(ValueError, match="hand_wrench_measured has 12"):
        add_experiment(DiagramBuilder(), scenario,
                       splices={"hand_wrench_measured": DrakePassThrough(5)})
    with pytest.raises(ValueError, match="unknown splice points"):
        add_experiment(DiagramBuilder(), scenario, splices={"plant_state": DrakePassThrough(5)})


class PassThrough(LeafSystem):
    """A user's system: its output is its input."""

    def __init__(self, size):
        super().__init__()
        u = self.DeclareVectorInputPort("u", size)
        self.DeclareVectorOutputPort("y", size, lambda c, o: o.SetFromVector(u.Eval(c)))


def _run_in_users_builder(scenario, duration=DURATION):
    """The experiment in a builder of the test's own, a user system on every logged port,
    each logged again after the user system."""
    builder = DiagramBuilder()
    exp = add_experiment(builder, scenario)
    assert isinstance(exp, Experiment) and exp.diagram is None
    mirrors = {}
    for name, port in exp.ports.items():
        user = builder.AddNamedSystem(f"user_{name}", PassThrough(port.size()))
        builder.Connect(port, user.get_input_port())
        mirrors[name] = LogVectorOutput(user.get_output_port(), builder,
                                        scenario.controller_period_s)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    exp.initialize(context)
    simulator.AdvanceTo(duration)
    return exp, context, mirrors


@pytest.fixture(scope="module", params=["modular", "fused"])
def users_run(request):
    scenario = dataclasses.replace(load_scenario("paper_position_only"),
                                   controller_stack=request.param)
    return _run_in_users_builder(scenario)


def test_ports_are_the_log_keys(users_run):
    exp, context, _ = users_run
    log = collect_log(exp, context)
    assert set(exp.ports) == set(exp.loggers)
    assert set(exp.ports) == set(log) - DERIVED
    for name, port in exp.ports.items():
        assert port.size() == log[name].shape[1], name
    assert len(log["t"]) > 0.9 * DURATION * exp.scenario.controller_rate_hz


def test_a_users_system_receives_the_logged_values(users_run):
    exp, context, mirrors = users_run
    log = collect_log(exp, context)
    for name, mirror in mirrors.items():
        seen = mirror.FindLog(context)
        n = len(log["t"])
        np.testing.assert_array_equal(seen.sample_times()[:n], log["t"], err_msg=name)
        np.testing.assert_array_equal(seen.data().T[:n], log[name], err_msg=name)


def test_users_diagram_runs_like_build_diagram(users_run):
    """Adding systems of one's own around the experiment changes nothing in it."""
    exp, context, _ = users_run
    mine = collect_log(exp, context)
    alone = build_diagram(exp.scenario)
    assert alone.diagram is not None and list(alone.ports) == list(exp.ports)
    simulator = Simulator(alone.diagram)
    alone.initialize(simulator.get_mutable_context())
    simulator.AdvanceTo(DURATION)
    theirs = collect_log(alone, simulator.get_context())
    assert set(mine) == set(theirs)
    for name in mine:
        np.testing.assert_array_equal(mine[name], theirs[name], err_msg=name)


def test_initialize_from_the_root_of_an_enclosing_diagram():
    """The experiment built into a diagram that is itself a subsystem of the root."""
    scenario = load_scenario("paper_position_only")
    inner = DiagramBuilder()
    exp = add_experiment(inner, scenario)
    outer = DiagramBuilder()
    experiment_diagram = outer.AddNamedSystem("experiment", inner.Build())
    root = outer.Build()
    simulator = Simulator(root)
    context = simulator.get_mutable_context()
    exp.initialize(context)
    plant = exp.world.plant
    q = plant.GetPositions(plant.GetMyContextFromRoot(context), exp.world.robot)
    np.testing.assert_allclose(q, exp.q0)
    assert experiment_diagram.GetSubsystemByName("plant") is plant
    simulator.AdvanceTo(DURATION)
    log = collect_log(exp, context)
    assert np.all(np.isfinite(log["joint_torque_commanded"]))
    assert len(log["t"]) > 0.9 * DURATION * scenario.controller_rate_hz


def test_initialize_leaves_the_context_as_set():
    """The warm-up tick runs on a copy: initialize's only effect is the initial state."""
    scenario = load_scenario("paper_position_only")
    builder = DiagramBuilder()
    exp = add_experiment(builder, scenario)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    exp.initialize(context)
    again = diagram.CreateDefaultContext()
    exp.initialize(again)  # already warmed up: state only
    np.testing.assert_array_equal(context.get_continuous_state_vector().CopyToVector(),
                                  again.get_continuous_state_vector().CopyToVector())
    for i in range(context.num_discrete_state_groups()):
        np.testing.assert_array_equal(context.get_discrete_state(i).value(),
                                      again.get_discrete_state(i).value())


def test_backend_options_pick_the_implementation():
    """`kinematics` and `bushing_model` choose Drake's own calls; the run agrees with the
    compiled implementations."""
    compiled = load_scenario("paper_position_only")
    drake = dataclasses.replace(compiled, kinematics="drake", bushing_model="drake")
    logs = {}
    for label, scenario in [("compiled", compiled), ("drake", drake)]:
        exp = build_diagram(scenario)
        assert exp.systems["arm_kinematics"].backend == scenario.kinematics
        assert exp.systems["hand_wrench_sensor"].backend == scenario.bushing_model
        simulator = Simulator(exp.diagram)
        exp.initialize(simulator.get_mutable_context())
        simulator.AdvanceTo(DURATION)
        logs[label] = collect_log(exp, simulator.get_context())
    for name, values in logs["compiled"].items():
        np.testing.assert_allclose(logs["drake"][name], values, rtol=1e-7, atol=1e-9,
                                   err_msg=name)


def test_the_public_api_imports_from_where_it_did():
    """The README's, the notebook's and users' imports of before diagrams/ had its floors
    keep working without a warning; the other old module paths work with a
    DeprecationWarning naming the new place, and are the same module objects."""
    import importlib
    import subprocess
    import sys
    import warnings

    code = ("import warnings; warnings.simplefilter('error')\n"
            "from diagrams.experiment import add_experiment, build_diagram\n"
            "from diagrams.scenario import load_scenario\n"
            "import diagrams.run, diagrams.metrics\n"
            "from diagrams.run import collect_log\n"
            "from diagrams.metrics import summarize\n"
            "from diagrams.validation import load_runs\n"
            "import systems.closed_chain, systems.math\n"
            "assert diagrams.run.collect_log is collect_log\n")
    subprocess.run([sys.executable, "-c", code], check=True,
                   cwd=pathlib.Path(__file__).resolve().parent.parent)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        old = importlib.import_module("diagrams.plant")
    assert old is importlib.import_module("diagrams.world.plant")
    assert any(issubclass(w.category, DeprecationWarning) and "diagrams.world.plant" in
               str(w.message) for w in caught)
