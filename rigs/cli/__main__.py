"""``python -m rigs.cli``: the golfrig command line."""
import sys

from rigs.cli.main import main

sys.exit(main())
