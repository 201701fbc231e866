"""What a run's logs say, computed after the run: summary.json (metrics.py, with the contact
and response metrics), the figures (figures.py: the paper's, figures_paper.py, and beyond,
figures_beyond.py), and the drawings of the diagram and the camera (diagram_graph.py,
view.py).

The public API:
"""

from diagrams.results.figures import load_run, make_all
from diagrams.results.metrics import summarize

__all__ = ["load_run", "make_all", "summarize"]
