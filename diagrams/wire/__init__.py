"""The controller on a robot's wire (docs/wire.md): the station (the simulated world and a
simulated Panda driver per arm) and the controller node, each a Drake diagram driven by a
loop whose handlers on a DrakeLcm decode the Panda's LCM messages (lcmt_panda_status,
lcmt_panda_command in torque mode) and lcmt_force_torque at 1 kHz with pydrake's types.

- `channels`: the channel names, the messages and their checks;
- `panda_driver`: SimulatedPandaDriver (torque mode, gravity added, the safe state) and
  StationPublisher (the station's messages, the wire's injected faults);
- `station`: add_station / build_station, StationLoop (the Panda's cycle: status, command,
  step), the station's logs and run folder;
- `controller_node`: build_controller_node and ControllerLoop (the
  controller driven by the status messages);
- `lockstep`: both in one process over memq://, tick by tick;
- `programs`: the two programs' command lines (scripts/run_station.py,
  scripts/run_controller.py).
"""
