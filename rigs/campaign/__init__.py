"""Test campaigns: many swings from one TOML file, judged per requirement, with the
report, the executors (local processes, Dask), warm-started planning (:mod:`rigs.campaign.warm`)
and the throughput helpers.

May import: :mod:`rigs.experiment`, :mod:`rigs.hil`, :mod:`rigs.plants` and everything
below them."""
