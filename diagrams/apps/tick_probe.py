"""Timing one controller tick: every custom system, at plant states recorded from a run."""

import time

import numpy as np
from pydrake.systems.analysis import Simulator


def record_states(exp, duration, samples):
    """(times, plant states) at `samples` instants of a simulated run of `duration` s."""
    sim = Simulator(exp.diagram)
    ctx = sim.get_mutable_context()
    exp.initialize(ctx)
    sim.Initialize()
    plant = exp.world.plant
    times, states = [], []
    for t in np.linspace(duration / samples, duration, samples):
        sim.AdvanceTo(t)
        times.append(ctx.get_time())
        states.append(plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(ctx)).copy())
    return times, states


def time_ticks(exp, recorded, warmup=20):
    """Median and 99th percentile (us) of one tick: sensing, kinematics, estimators, PI
    (output and its discrete update) and the controller's torque, from a fresh state."""
    times, states = recorded
    ctx = exp.diagram.CreateDefaultContext()
    exp.initialize(ctx)
    plant = exp.world.plant
    pc = plant.GetMyMutableContextFromRoot(ctx)
    controller = exp.controller  # its torque pulls the world's sensors too
    torque = controller.joint_torque_output
    ctrl_ctx = controller.GetMyContextFromRoot(ctx)
    update = (controller.EvalUniquePeriodicDiscreteUpdate
              if controller.GetUniquePeriodicDiscreteUpdateAttribute() is not None else None)
    upd_ctx = ctrl_ctx
    out = []
    for k, (t, x) in enumerate(zip(times, states)):
        ctx.SetTime(t)
        plant.SetPositionsAndVelocities(pc, x)
        t0 = time.perf_counter()
        torque.Eval(ctrl_ctx)
        if update is not None:
            update(upd_ctx)
        dt = time.perf_counter() - t0
        if k >= warmup:
            out.append(dt * 1e6)
    out = np.array(out)
    return {"median_us": float(np.median(out)), "p99_us": float(np.percentile(out, 99)),
            "samples": int(len(out))}
