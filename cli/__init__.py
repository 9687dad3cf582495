"""The penalopt command line (installed as the ``penalopt_cli`` package)."""
