"""The applications: running a scenario and writing its folder (run.py), the command line
(cli.py), the live view (live.py), the comparison report (report.py), the Dask sweep
(sweep.py, sweep_cli.py), the reach study, the kinematics search (kinematics_search.py,
kinematics_runs.py, kinematics_report.py), the benchmark and its tick probe, and plot_run.
Each script of scripts/ is its arguments and one call of a `main` here.

The public API:
"""

from diagrams.apps.run import RunResult, collect_log, simulate, write_results

__all__ = ["RunResult", "collect_log", "simulate", "write_results"]
