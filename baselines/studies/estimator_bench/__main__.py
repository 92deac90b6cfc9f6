"""``python -m baselines.studies.estimator_bench``."""

import sys

from baselines.studies.estimator_bench.cli import main

sys.exit(main())
