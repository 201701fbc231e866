"""Figures of a run, from its logs (never from inside a system), after the paper's Figs. 3-5
and beyond them.

Every figure reads only a run's `log` (log.npz's arrays) and `summary` (summary.json's
dict): a `RunResult` of `diagrams.apps.run` right after a run, or a `RunData` loaded from a
results folder by `load_run`, so that `scripts/plot_run.py` redraws a folder's figures
without running it again, with the same code as the run itself (`make_all`). The paper's
figures are in diagrams/results/figures_paper.py, the others in diagrams/results/figures_beyond.py.
"""

from __future__ import annotations

import pathlib

from diagrams.files import atomic_path
from diagrams.results.figures_beyond import (  # noqa: F401 (re-exported)
    fig_contact,
    fig_internal_comparison,
    fig_internal_forces,
    fig_response,
)
from diagrams.results.figures_paper import (  # noqa: F401 (re-exported)
    RunData,
    RunDirError,
    fig_interaction_force,
    fig_joint_angles,
    fig_object_pose,
    load_run,
)


FIGURES = ["fig3_object_pose.png", "fig4_joint_angles.png", "fig5_interaction_force.png",
           "fig_internal_forces.png", "fig_response.png", "fig_contact.png"]


def make_all(run, out_dir: pathlib.Path, comparison=None) -> list:
    """Every figure of a run (a RunResult or a RunData) into out_dir, each written
    atomically; returns the paths written (none for a run of fewer than two samples).
    `comparison`: a run whose commanded joints Fig. 4 overlays."""
    out_dir = pathlib.Path(out_dir)
    if len(run.log["t"]) < 2:
        return []
    written = []
    for name, draw in zip(FIGURES, [fig_object_pose,
                                    lambda r, p: fig_joint_angles(r, p, comparison),
                                    fig_interaction_force, fig_internal_forces,
                                    fig_response, fig_contact]):
        if name == "fig_response.png" and not run.summary.get("response"):
            continue  # no push or reference step: no response figure
        if name == "fig_contact.png" and "contact_normal" not in run.summary:
            continue  # no environment: no contact figure
        with atomic_path(out_dir / name) as tmp:
            draw(run, tmp)
        written.append(out_dir / name)
    return written
