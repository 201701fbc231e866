"""Both programs' diagrams in one process over memq://, advanced tick by tick
(deterministic): the station to t_k (it publishes the status and F/T of t_k), then the
controller (it ticks at t_k and publishes its commands, which the station's driver applies
in the plant's steps to t_{k+1}: the Panda's cycle, docs/wire.md "Timing"). One
DrakeLcm("memq://") serves both loops' handlers: memq delivers only within one DrakeLcm
instance."""

from __future__ import annotations

import time
from dataclasses import dataclass

from pydrake.lcm import DrakeLcm

from diagrams.scenario.fields import Scenario
from diagrams.wire.controller_node import ControllerLoop, build_controller_node, node_log
from diagrams.wire.station import StationLoop, build_station


@dataclass
class LockstepRun:
    station: object
    node: object
    loop: ControllerLoop
    station_context: object
    station_log: dict
    node_log: dict
    wall_s: float
    error: str = ""


def run_lockstep(scenario: Scenario, duration_s: float, wire_rate_hz: float = 1000.0,
                 stack: str = "fused", faults=(), idle_torque: str = "hold",
                 sample: str = "after_step", lcm=None) -> LockstepRun:
    """`lcm`: a DrakeLcm("memq://") of the caller's (to listen in), else a new one."""
    lcm = lcm if lcm is not None else DrakeLcm("memq://")
    station = build_station(scenario, lcm, wire_rate_hz=wire_rate_hz, faults=faults,
                            idle_torque=idle_torque, sample=sample)
    node = build_controller_node(scenario, wire_rate_hz=wire_rate_hz, stack=stack,
                                 duration_s=duration_s)
    loop = ControllerLoop(node, lcm)
    st = StationLoop(station, lcm)
    n = int(round(duration_s / station.wire_period_s))
    wall0 = time.perf_counter()
    error = ""
    try:
        for k in range(n + 1):
            st.advance(k)  # the status of t_k out
            loop.step()  # the command of t_k out
    except RuntimeError as e:  # a sensor fault stop, a divergence: the logs so far
        error = f"{type(e).__name__}: {e}"
    wall = time.perf_counter() - wall0
    return LockstepRun(station, node, loop, st.context, st.log(),
                       node_log(node, loop.context), wall, error)
