"""golfrig's shared maths: parameters, arm dynamics, joint stops, pseudo link, control law.

This package is bundled into both FMUs (``build_fmus.py``) and imported by the rigs. It is
stateless: pure functions on floats and immutable parameter tuples, so two FMUs sharing one
interpreter share nothing mutable.
"""

__version__ = "0.1.0"
