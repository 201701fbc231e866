"""Benchmark: our controller against Drake's C++ InverseDynamicsController and the plant's floor.

All cases run in one process on the paper's scenario (paper_position_only), each repeated
(--repeats, at least 3; min and median reported):

1. ours      the full experiment diagram (loggers on, no Meshcat): wall time, real-time factor;
             both the default modular diagram (one system per equation; the keys without a
             prefix) and `controller_stack: fused` (the same computations in one system;
             keys fused_*)
2. baseline  the same plant, plant settings, rate and duration driven by Drake's C++
             InverseDynamicsController (joint PD + inverse dynamics on the arm-only plant,
             holding the initial posture)
3. floor     the same plant with constant actuation and no controller; and "python floor":
             the same constant torque from a do-nothing Python LeafSystem that reads the arm
             state (one port callback per tick: the least any Python controller costs; built, as the project's systems are, on systems.leaf_system.WitnessFreeLeafSystem)
4. tick      one tick of everything custom (sensing, estimators, PI, controller), timed over
             plant states recorded from the run: median and 99th percentile (us)
5. math      the closed-chain transformation (G, h, E and eq. 10) with the explicit E, the
             numerical E and the open-chain (full pose, E = I) form, for two hands and three
             fingers (us/call): compiled, as the controller runs it (the ratio keys), and the
             plain-numpy reference (closed_chain_numpy_us)
6. scaling   the numerical closed-chain transformation for n = 2, 3, 4, 6, 8 contacts

It also re-runs the paper's experiment and checks its summary numbers against
--reference (a summary.json; default results/paper_position_only/summary.json if present)
to 1e-6 relative, so speed work cannot silently change the physics.
"""

import argparse
import dataclasses
import json
import os
import pathlib
import platform
import statistics
import time
import timeit

# The checkout (for the default results/ folders).
ROOT = pathlib.Path(__file__).resolve().parents[2]

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from systems.leaf_system import WitnessFreeLeafSystem
from diagrams.experiment.build import build_diagram
from diagrams.files import write_text_atomic
from diagrams.world.plant import (
    add_plant,
    joint_positions,
    make_controller_plant,
    set_initial_state,
)
from diagrams.apps.run import simulate
from diagrams.scenario.fields import load_scenario, robot_of
from diagrams.apps.tick_probe import record_states, time_ticks

CHECKED_KEYS = ["object_position_drift_max_m", "object_rotation_final_deg",
                "interaction_force_final_N", "joints_final_deg", "interaction_force_settling_s"]


def _cpu():
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def _version(package):
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return "unknown"


def _stats(values):
    return {"min": min(values), "median": statistics.median(values), "all": values}


def run_ours(scenario, duration):
    exp = build_diagram(scenario)
    sim = Simulator(exp.diagram)
    exp.initialize(sim.get_mutable_context())
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(duration)
    return time.perf_counter() - t0, exp, sim


def _ConstantTorqueInPython(n_state, tau):
    class ConstantTorqueInPython(WitnessFreeLeafSystem):
        def __init__(self):
            super().__init__()
            state = self.DeclareVectorInputPort("arm_state", n_state)
            self.DeclareVectorOutputPort(
                "tau", len(tau), lambda c, o: (state.Eval(c), o.SetFromVector(tau)))

    return ConstantTorqueInPython()


def _plant_only(scenario, controller):
    grasp = robot_of(scenario)
    builder = DiagramBuilder()
    world = add_plant(builder, grasp, scenario.bushing, scenario.plant)
    nq = len(world.joint_names)
    q0 = joint_positions(world.joint_names, world.joints,
                         scenario.initial_state.joint_positions_deg)
    if controller is True:
        cplant = make_controller_plant(grasp)
        kp, kd = np.full(nq, 600.0), np.full(nq, 50.0)
        idc = builder.AddSystem(InverseDynamicsController(cplant, kp, np.zeros(nq), kd, False))
        builder.Connect(world.robot_state_output,
                        idc.get_input_port_estimated_state())
        ref = builder.AddSystem(ConstantVectorSource(np.concatenate([q0, np.zeros(nq)])))
        builder.Connect(ref.get_output_port(), idc.get_input_port_desired_state())
        builder.Connect(idc.get_output_port_control(),
                        world.robot_actuation_input)
    else:
        # Gravity-compensating constant torque at the initial posture.
        cplant = make_controller_plant(grasp)
        cc = cplant.CreateDefaultContext()
        cplant.SetPositions(cc, q0)
        tau = -cplant.CalcGravityGeneralizedForces(cc)
        if controller == "python":
            # The same torque from a Python LeafSystem that reads the arm state: what any
            # Python controller pays for one port callback per tick, doing nothing.
            u = builder.AddSystem(_ConstantTorqueInPython(2 * nq, tau))
            builder.Connect(world.robot_state_output, u.get_input_port())
        else:
            u = builder.AddSystem(ConstantVectorSource(tau))
        builder.Connect(u.get_output_port(), world.robot_actuation_input)
    diagram = builder.Build()
    return diagram, world, set_initial_state


def run_plant_only(scenario, duration, controller):
    diagram, world, set_initial_state = _plant_only(scenario, controller)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    set_initial_state(world, world.plant.GetMyMutableContextFromRoot(ctx),
                      scenario.initial_state)
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(duration)
    return time.perf_counter() - t0


def controller_tick(scenario, duration=2.0, samples=400):
    """Times one tick of all custom systems at plant states recorded from a run."""

    exp = build_diagram(scenario)
    states = record_states(exp, duration, samples)
    return time_ticks(exp, states)


class _InterleavedTimer:
    """Callables collected first, then timed in interleaved rounds, each keeping its best
    round: the machine's speed drifts over seconds, and timing one case after another would
    put that drift into the ratios."""

    def __init__(self):
        self.entries = []

    def add(self, fn):
        """Registers fn (called once now, to compile it); returns its [fn, best s] entry."""
        fn()
        self.entries.append([fn, np.inf])
        return self.entries[-1]

    def run(self, rounds, number):
        for _ in range(rounds):
            for entry in self.entries:
                entry[1] = min(entry[1], timeit.timeit(entry[0], number=number) / number)


def _closed_chain_case(timer, rng, grasp, types, task_name, method):
    """Registers one closed-chain case (random r, J, Jdot v, w): the compiled transform and
    the numpy reference; returns their two timer entries."""
    from systems.math import annihilator as ann
    from systems.closed_chain import (
        HAND,
        annihilator,
        closed_chain,
        grasp_matrix,
        num_constraints,
        task_selection,
        velocity_product,
    )

    n, m = len(types), num_constraints(types)
    r = rng.normal(size=(n, 3)) * 0.2
    J = rng.normal(size=(m, 14))
    Jdv = rng.normal(size=m)
    w = rng.normal(size=3)
    task = task_selection(task_name)
    hand = np.array([t == HAND for t in types])
    SpS = task.S_plus @ task.S
    S_perp = np.ascontiguousarray(task.S_perp, dtype=float)
    mode = ann.annihilator_mode(types, task_name, task.S_perp.shape[1], method)

    def numpy_once():
        G = grasp_matrix(r, types)
        h = velocity_product(w, r, types)
        E = annihilator(grasp, task, G, r, method)
        return closed_chain(E, J, Jdv, G, task, h)

    return (timer.add(lambda: ann.closed_chain_transform(mode, r, hand, J, Jdv, w, SpS, S_perp)),
            timer.add(numpy_once))


_CLOSED_CHAIN_CASES = {
    "open_chain_full_pose_us": ("full_pose", "explicit"),
    "explicit_position_only_us": ("position_only", "explicit"),
    "numerical_position_only_us": ("position_only", "numerical"),
    "explicit_orientation_only_us": ("orientation_only", "explicit"),
    "numerical_orientation_only_us": ("orientation_only", "numerical"),
}


def closed_chain_math(repeats=2000):
    """Cost per call (us) of the closed-chain transformation, G and h included: as the
    controller computes it (compiled, systems/math/annihilator.closed_chain_transform) and
    through the matrix-form API of systems/closed_chain.py (E formed, products with E; the
    `*_numpy_us` keys, kept for the JSON interface)."""
    from systems.closed_chain import contact_types_of

    rng = np.random.default_rng(0)
    timer = _InterleavedTimer()
    compiled, reference = {}, {}
    for grasp in ["two_hands", "three_fingers"]:
        types = contact_types_of(grasp)
        compiled[grasp], reference[grasp] = {}, {}
        for key, (task_name, method) in _CLOSED_CHAIN_CASES.items():
            compiled[grasp][key], reference[grasp][key] = _closed_chain_case(
                timer, rng, grasp, types, task_name, method)
    scaling, scaling_numpy = {}, {}
    for n in [2, 3, 4, 6, 8]:
        scaling[str(n)], scaling_numpy[str(n)] = _closed_chain_case(
            timer, rng, ("hand",) * n, ("hand",) * n, "position_only", "numerical")
    timer.run(rounds=50, number=max(repeats // 10, 1))

    def us(tree):
        return {k: (1e6 * v[1] if isinstance(v, list) else us(v)) for k, v in tree.items()}

    return us(compiled), us(scaling), us(reference), us(scaling_numpy)


def check_reference(summary, reference):
    """Relative differences of the checked summary numbers (max over entries)."""
    worst = {}
    for key in CHECKED_KEYS:
        a, b = summary.get(key), reference.get(key)
        if isinstance(a, dict):
            a, b = [a[k] for k in sorted(a)], [b[k] for k in sorted(b)]
        a = np.atleast_1d(np.asarray(a, float))
        b = np.atleast_1d(np.asarray(b, float))
        scale = np.maximum(np.abs(b), 1e-9)
        worst[key] = float(np.max(np.abs(a - b) / scale))
    return worst


def _parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds (10)")
    p.add_argument("--repeats", type=int, default=3, help="repeats per case (>= 3)")
    p.add_argument("--json", metavar="FILE", help="write the results as JSON")
    p.add_argument("--reference", metavar="SUMMARY.json",
                   help="summary.json to compare the paper's experiment with")
    args = p.parse_args(argv)
    if args.repeats < 3:
        p.error("--repeats must be at least 3")
    return args


def time_whole_runs(scenario, fused_scenario, d, repeats) -> dict:
    """Wall times (s) of every whole-run case, repeated, interleaved case by case."""
    walls = {"ours": [], "fused": [], "baseline": [], "floor": [], "python_floor": []}
    for k in range(repeats):
        walls["ours"].append(run_ours(scenario, d)[0])
        walls["fused"].append(run_ours(fused_scenario, d)[0])
        walls["baseline"].append(run_plant_only(scenario, d, controller=True))
        walls["floor"].append(run_plant_only(scenario, d, controller=False))
        walls["python_floor"].append(run_plant_only(scenario, d, controller="python"))
        print(f"  repeat {k + 1}: ours {walls['ours'][-1]:.2f} s, "
              f"ours fused {walls['fused'][-1]:.2f} s, "
              f"baseline {walls['baseline'][-1]:.2f} s, floor {walls['floor'][-1]:.2f} s, "
              f"python floor {walls['python_floor'][-1]:.2f} s", flush=True)
    return {name: _stats(values) for name, values in walls.items()}


def _ratio(math, grasp, key):
    return math[grasp][key] / math[grasp]["open_chain_full_pose_us"]


def make_result(scenario, d, walls, tick, tick_fused, math_results) -> dict:
    """The JSON result (its keys are the benchmark's interface: keep them)."""
    math, scaling, math_numpy, scaling_numpy = math_results
    o, b, f = walls["ours"], walls["baseline"], walls["floor"]
    fu, pf = walls["fused"], walls["python_floor"]
    return {
        "scenario": "paper_position_only",
        "sim_time_s": d,
        "controller_rate_hz": scenario.controller_rate_hz,
        "plant_time_step_s": scenario.plant.time_step,
        "ours_wall_s": o, "baseline_wall_s": b, "floor_wall_s": f,
        "realtime_factor": d / o["median"],
        "realtime_factor_best": d / o["min"],
        "baseline_realtime_factor": d / b["median"],
        "floor_realtime_factor": d / f["median"],
        "wall_ratio_vs_baseline": o["median"] / b["median"],
        "controller_tick_us_median": tick["median_us"],
        "controller_tick_us_p99": tick["p99_us"],
        "controller_tick_samples": tick["samples"],
        "python_floor_wall_s": pf,
        "python_floor_realtime_factor": d / pf["median"],
        "python_floor_wall_ratio_vs_baseline": pf["median"] / b["median"],
        "fused_wall_s": fu,
        "fused_realtime_factor": d / fu["median"],
        "fused_wall_ratio_vs_baseline": fu["median"] / b["median"],
        "fused_controller_tick_us_median": tick_fused["median_us"],
        "fused_controller_tick_us_p99": tick_fused["p99_us"],
        "closed_chain_us": math,
        "closed_chain_numpy_us": math_numpy,
        "scaling_numpy": scaling_numpy,
        "closed_chain_ratio_explicit_vs_open": _ratio(math, "two_hands",
                                                      "explicit_position_only_us"),
        "closed_chain_ratio_numeric_vs_open": _ratio(math, "two_hands",
                                                     "numerical_position_only_us"),
        "closed_chain_ratio_explicit_vs_open_three_fingers": _ratio(
            math, "three_fingers", "explicit_position_only_us"),
        "closed_chain_ratio_numeric_vs_open_three_fingers": _ratio(
            math, "three_fingers", "numerical_position_only_us"),
        "scaling": scaling,
        "machine": {"cpu": _cpu(), "cores": os.cpu_count(), "platform": platform.platform()},
        "versions": {"python": platform.python_version(), "drake": _version("drake"),
                     "numpy": np.__version__, "numba": _version("numba"),
                     "scipy": _version("scipy")},
        "targets": {"wall_ratio_vs_baseline": "<= 2", "realtime_factor": ">= 5",
                    "controller_tick_us_median": "<= 60", "controller_tick_us_p99": "<= 200",
                    "closed_chain_ratio_explicit_vs_open": "<= 1.1",
                    # with the F/T sensor on the world side (the controller with a robot's
                    # ports): modular <= 3.6, fused <= 1.8 the baseline
                    "wall_ratio_vs_baseline_robot_ports": "<= 3.6",
                    "fused_wall_ratio_vs_baseline": "<= 1.8"},
    }


def physics_check(scenario, d, ref_path):
    """Re-runs the paper's experiment and compares it with the summary.json at ref_path
    (None if there is none)."""
    if not pathlib.Path(ref_path).is_file():
        return None
    reference = json.loads(pathlib.Path(ref_path).read_text())
    run = simulate(scenario, name="paper_position_only",
                   duration_s=reference.get("sim_time_s", d), progress=False)
    diffs = check_reference(run.summary, reference)
    return {"reference": str(ref_path), "max_relative_difference": diffs,
            "unchanged": all(v <= 1e-6 for v in diffs.values())}


def print_report(result, walls, tick, tick_fused, math_results, d):
    """The console summary of the results."""
    math, scaling, math_numpy, _ = math_results
    rows = [("ours (full diagram, loggers on)", walls["ours"]),
            ("ours, fused (controller_stack: fused)", walls["fused"]),
            ("baseline (C++ InverseDynamicsController)", walls["baseline"]),
            ("floor (plant, constant torque)", walls["floor"]),
            ("python floor (constant torque from Python)", walls["python_floor"])]
    print(f"\n{'case':44s} {'wall min / median':>20s} {'real-time':>10s}")
    for label, w in rows:
        wall = f"{w['min']:.2f} / {w['median']:.2f} s"
        rtf = f"{d / w['median']:.2f}x"
        print(f"{label:44s} {wall:>20s} {rtf:>10s}")
    print(f"wall ratio ours / baseline (median): {result['wall_ratio_vs_baseline']:.2f} "
          "(target <= 3.6 with the F/T sensor on the world side)")
    print(f"wall ratio ours fused / baseline (median): "
          f"{result['fused_wall_ratio_vs_baseline']:.2f} (target <= 1.8)")
    print(f"controller tick: median {tick['median_us']:.1f} us, p99 {tick['p99_us']:.1f} us "
          f"(targets 60 / 200); fused: median {tick_fused['median_us']:.1f} us, "
          f"p99 {tick_fused['p99_us']:.1f} us")
    for g, res in math.items():
        print(f"closed-chain math (compiled), {g}: "
              + ", ".join(f"{k[:-3]} {v:.1f} us" for k, v in res.items()))
        print(f"closed-chain math (numpy reference), {g}: "
              + ", ".join(f"{k[:-3]} {v:.1f} us" for k, v in math_numpy[g].items()))
    print(f"explicit / open-chain: {result['closed_chain_ratio_explicit_vs_open']:.2f} "
          f"(target <= 1.1); numerical / open-chain: "
          f"{result['closed_chain_ratio_numeric_vs_open']:.2f}")
    print("numerical E scaling (contacts: us): "
          + ", ".join(f"{n}: {v:.1f}" for n, v in scaling.items()))
    check = result.get("physics_check")
    if check is not None:
        print(f"physics unchanged vs {check['reference']}: {check['unchanged']} "
              f"{check['max_relative_difference']}")


def main(argv=None):
    args = _parse_args(argv)
    scenario = load_scenario("paper_position_only")
    d = args.duration
    print(f"benchmark: paper_position_only, {d:g} s simulated, controller "
          f"{scenario.controller_rate_hz:g} Hz, plant step {scenario.plant.time_step:g} s, "
          f"{args.repeats} repeats", flush=True)
    fused_scenario = dataclasses.replace(scenario, controller_stack="fused")
    walls = time_whole_runs(scenario, fused_scenario, d, args.repeats)
    tick = controller_tick(scenario)
    tick_fused = controller_tick(fused_scenario)
    math_results = closed_chain_math()
    result = make_result(scenario, d, walls, tick, tick_fused, math_results)
    ref_path = args.reference or ROOT / "results" / "paper_position_only" / "summary.json"
    check = physics_check(scenario, d, ref_path)
    if check is not None:
        result["physics_check"] = check
    print_report(result, walls, tick, tick_fused, math_results, d)
    if args.json:
        write_text_atomic(args.json, json.dumps(result, indent=2))
        print(f"wrote {args.json}")
    return 0
