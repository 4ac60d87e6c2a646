"""golfrig's rig around the FMUs, one room per purpose (docs/architecture.md): cosim, plan,
verify, robots, plants, hil, experiment, campaign, outputs, the CLI and the Python API."""
