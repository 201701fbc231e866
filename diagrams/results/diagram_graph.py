"""A readable GraphViz drawing of the experiment's diagram: the controller and what it is
wired to, without the loggers (diagram_controller.dot / .svg of a run folder).

Drake's own `Diagram.GetGraphvizString(max_depth=1)` (diagram.dot / diagram.svg) draws
every system with every port: the loggers (one Multiplexer into one VectorLogSink), the
Meshcat visualizer and the plant's 38 ports, most of them unconnected, which makes it about 3150 x 870 pt. This one
draws the same systems and connections from the built diagram's `connection_map()`, but

- leaves out the loggers (VectorLogSink and its Multiplexer), the visualizer (MeshcatVisualizer) and the
  scene graph (the plant's geometry, which no controller system reads);
- lists only the ports that are connected;
- groups the systems in three clusters: the simulated world (plant, the scenario's
  push, the robot's sensors), the references (q*, y*) and the controller (one system with
  a robot's ports, drawn as one box; diagram.dot shows inside it); the torque's edge
  back into the plant does not set the layout, so the signals flow left to right.

The text needs no Graphviz; `dot -Tsvg` renders it.
"""

from __future__ import annotations

import html

# Systems that are not part of the picture of the controller (by their C++/Python type).
HIDDEN_TYPES = ("VectorLogSink", "MeshcatVisualizer", "SceneGraph")
# ... and by name: the Multiplexer that gathers the logged signals (experiment/build.py).
HIDDEN_NAMES = ("logged_signals",)
# The world side of the boundary: the plant, the scenario's push, the robot's sensors.
WORLD = ("plant", "external_wrench", "hand_wrench_sensor", "sensor_fault_injector",
         "joint_state_sensor", "contact_monitor", "torque_zero_order_hold")
REFERENCES = ("joint_position_desired", "object_pose_desired",  # the scenario's sources,
              "joint_target_sliders", "object_pose_sliders")  # or the live view's
CLUSTERS = (("world", "simulated world", "#f4f4f4"),
            ("references", "references (q*, y*)", "#eef4fb"),
            ("controller", "controller", "#fdf5e6"))


def _type_name(system) -> str:
    return type(system).__name__.split("_\U0001d4e3")[0]  # "VectorLogSink_𝓣float𝓤" -> ...


def _hidden(system) -> bool:
    return (system.get_name() in HIDDEN_NAMES
            or any(_type_name(system).startswith(t) for t in HIDDEN_TYPES))


def _cluster(system) -> str:
    name = system.get_name()
    if name in WORLD:
        return "world"
    if name in REFERENCES:
        return "references"
    return "controller"


def _node(key, system, inputs, outputs) -> str:
    """An HTML-label node: the system's name and type, its connected inputs on the left
    and outputs on the right."""
    rows = max(len(inputs), len(outputs), 1)
    cells = [f'<TR><TD COLSPAN="2" BGCOLOR="white"><B>{html.escape(system.get_name())}</B>'
             f'<BR/><FONT POINT-SIZE="9">{html.escape(_type_name(system))}</FONT></TD></TR>']
    for r in range(rows):
        left = (f'<TD PORT="u{inputs[r]}" ALIGN="LEFT">'
                f'{html.escape(system.get_input_port(inputs[r]).get_name())}</TD>'
                if r < len(inputs) else '<TD BORDER="0"></TD>')
        right = (f'<TD PORT="y{outputs[r]}" ALIGN="RIGHT">'
                 f'{html.escape(system.get_output_port(outputs[r]).get_name())}</TD>'
                 if r < len(outputs) else '<TD BORDER="0"></TD>')
        cells.append(f"<TR>{left}{right}</TR>")
    table = ('<TABLE BORDER="0" CELLBORDER="1" CELLSPACING="0" CELLPADDING="4">'
             + "".join(cells) + "</TABLE>")
    return f"  {key} [shape=none, margin=0, label=<{table}>];"


def controller_graphviz(diagram) -> str:
    """The GraphViz (DOT) text of `diagram` (the experiment's built Diagram) without its
    loggers, visualizer and scene graph, only connected ports shown, systems grouped in
    clusters."""
    systems = [s for s in diagram.GetSystems() if not _hidden(s)]
    key = {id(s): f"s{i}" for i, s in enumerate(systems)}
    edges = []  # (source system, output index, destination system, input index)
    for (dst, in_index), (src, out_index) in diagram.connection_map().items():
        if id(src) in key and id(dst) in key:
            edges.append((src, int(out_index), dst, int(in_index)))
    edges.sort(key=lambda e: (key[id(e[0])], e[1], key[id(e[2])], e[3]))
    used_in = {id(s): sorted({e[3] for e in edges if e[2] is s}) for s in systems}
    used_out = {id(s): sorted({e[1] for e in edges if e[0] is s}) for s in systems}
    lines = [f"digraph {html.escape(diagram.get_name() or 'diagram').replace('-', '_')}"
             f"_controller {{",
             "  rankdir=LR; ranksep=0.3; nodesep=0.15;", "  newrank=true;",
             '  node [fontname="Helvetica", fontsize=11];',
             '  edge [color="#555555", arrowsize=0.7];',
             "  // The experiment's diagram without its loggers, visualizer and scene graph,",
             "  // connected ports only (diagram.dot has every system and port).",
             '  label="without loggers, connected ports only (diagram.svg: every system and '
             'port)"; labelloc=t; fontname="Helvetica";']
    for cluster, label, colour in CLUSTERS:
        members = [s for s in systems if _cluster(s) == cluster]
        if not members:
            continue
        lines += [f"  subgraph cluster_{cluster} {{",
                  f'    label="{label}"; style=filled; color="#bbbbbb"; '
                  f'fillcolor="{colour}";']
        lines += ["  " + _node(key[id(s)], s, used_in[id(s)], used_out[id(s)])
                  for s in members]
        lines.append("  }")
    for src, out_index, dst, in_index in edges:
        feedback = " [constraint=false]" if _cluster(dst) == "world" else ""
        lines.append(f"  {key[id(src)]}:y{out_index}:e -> {key[id(dst)]}:u{in_index}:w"
                     f"{feedback};")
    lines.append("}")
    return "\n".join(lines) + "\n"
