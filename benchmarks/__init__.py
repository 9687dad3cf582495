"""penalopt benchmark suite (see benchmarks/README.md); not part of the installed package."""
