"""The ``golfrig`` command line: argument parsing and one command per module.

The top of the tree: may import every other room of :mod:`rigs` and ``build_fmus``."""
