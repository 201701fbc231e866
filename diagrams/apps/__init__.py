"""The applications: what the scripts in scripts/ run (each script is its arguments and one
call of a `main` here)."""
