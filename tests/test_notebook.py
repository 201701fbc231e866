"""notebooks/tutorial.ipynb runs top to bottom (nbclient, the `python3` kernel of
ipykernel, which jupyter_client starts with this interpreter), so it cannot rot; and it
does what it says: plots from the loggers, a LeafSystem of its own, the diagram."""

import pathlib

import ipykernel  # noqa: F401  (the [test] extra: nbclient, ipykernel, nbformat)
import nbclient
import nbformat

NOTEBOOK = pathlib.Path(__file__).resolve().parent.parent / "notebooks" / "tutorial.ipynb"
# Per cell: the first cell that simulates also compiles numba's kernels on a machine
# without their on-disk cache (a few minutes on 2 cores).
CELL_TIMEOUT_S = 900


def test_tutorial_notebook_runs(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert nb.metadata.kernelspec.name == "python3"
    client = nbclient.NotebookClient(
        nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()  # raises CellExecutionError, with the cell and its traceback
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    for word in ["add_experiment", "LeafSystem", "exp.ports[", "exp.initialize",
                 "FindLog", "controller_graphviz"]:
        assert word in code, word
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "simulated 2.00 s" in text
    assert "torque_norm drawn: True" in text
    # the figure of the loggers is inline (a PNG), and the diagram is an SVG or its text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert images, "no inline figure"
    assert any("image/svg+xml" in o.get("data", {}) for o in outputs) or \
        "the DOT text begins" in text
    assert not any(o.output_type == "error" for o in outputs)
