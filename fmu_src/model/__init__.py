"""The model's maths: parameters, arm dynamics, joint stops, pseudo link, control law.

Pure functions on floats and immutable parameter tuples (no FMI, no module-level mutable
state): the one copy of every equation, imported by both FMUs, the references, the
stability analysis and the code generators. May import: the standard library only."""
