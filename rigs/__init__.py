"""golfrig rigs: co-simulation master, references, planner, analyses, scenarios and the CLI."""
