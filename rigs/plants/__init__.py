"""Plants that are not golfrig's: the plant contract, SSP mappings of vendor FMUs, the
plant checker, the SSP export of a swing and a plant FMU run in a child process
(``isolate``).

May import: :mod:`rigs.plan` and everything below it."""
