"""Plants that are not golfrig's: the plant contract, SSP mappings of vendor FMUs, the
plant checker and the SSP export of a swing.

May import: :mod:`rigs.plan` and everything below it."""
