"""The paper's experiment (IV-B): the offline plan as feedforward + PD on a robot that is
not the model.

May import: :mod:`rigs.hil`, :mod:`rigs.plants`, :mod:`rigs.plan` and everything below."""
