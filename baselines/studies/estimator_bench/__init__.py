"""Estimator bench: how fast and how well each stiffness estimator follows the probe's true
stiffness, against the least-squares (Cramer-Rao) bound.

``python -m baselines.studies.estimator_bench`` records the probe channel of ``static_cubes`` (sharp
edges) and ``pulsating_membrane`` (smooth patches, moving surface) under the paper's
fixed-gain controller -- the same trajectory for every estimator -- on each backend, trial and
condition (nominal; sensor noise x3; probe amplitude halved), then runs every estimator on
the recorded band-passed channels, exactly as the policies feed them, and reports:

* ``t_5pct_s``: after each sharp edge, the time until the estimate enters and then stays
  within 5 % of the true probe stiffness for 0.2 s (median over edges and trials);
* ``edge_err``: the median of ``K_hat`` over the 0.2 s starting 0.3 s after each edge,
  against the true stiffness there (the worst edge's relative error, median over trials);
* ``flat_err`` / ``flat_spread``: on the flat of each cube, the median absolute relative error
  and the relative standard deviation of ``K_hat`` (worst cube);
* ``bound``: the least-squares bound on the relative spread of an estimate made from the
  estimator's own memory (``N`` samples, :data:`MEMORY_S`), ``sigma / (K A sqrt(N / 2))``
  with ``sigma`` the sensor noise and ``A`` the probe amplitude, on the softest cube;
  ``efficiency = bound / spread`` (1: as good as least squares on the same data);
  ``bound_time_s``: the data the bound needs for 5 % at one sigma there;
* ``edge_err_max``: the worst edge of the worst trial (the median of ``K_hat`` over
  0.3-0.5 s after the edge against the truth);
* ``moving_err``: on pulsating_membrane, the median ``|K_hat / K - 1|`` in contact.

``K_hat`` is the estimator's output plus the probe's known inertia ``m (2 pi f)^2`` (as the
policies use it). The same estimators run on your own records through
:func:`baselines.estimators.estimate_record`; the bench checks that path too (``record``
rows: the raw shaft displacement and wrist force through ``estimate_record``).

``--diagnose`` measures, on static_cubes, what separates the wrist's probe response from the
true probe stiffness (:func:`diagnose`: the sensor's lag behind the contact force, the tool
face's own 20 Hz motion, the realised probe amplitude, the sensor error against its noise);
``--loop`` runs ``predictive_ff`` with each estimator on pulsating_membrane and cardiac, seeds
0-3, through the leaderboard's episode runner (:func:`loop_bench`, with
:func:`loop_probe_diagnostic`: how often the policy's gate holds, the estimator's own error,
the tool's 20 Hz motion the loop makes).

The modules, one job each (every public name is imported here): ``records`` (an episode
recorded, an estimator run on it), ``tracking`` (the bench's metrics and tables), ``sensor``
(``--diagnose``), ``loop`` (``--loop``), ``cli`` (the command line).
"""

from __future__ import annotations

from baselines.studies.estimator_bench.cli import main
from baselines.studies.estimator_bench.loop import loop_bench, loop_markdown, loop_probe_diagnostic
from baselines.studies.estimator_bench.records import (
    ESTIMATOR_SET,
    estimator_kwargs,
    record_episode,
    run_estimator,
)
from baselines.studies.estimator_bench.sensor import diagnose, diagnose_markdown
from baselines.studies.estimator_bench.tracking import (
    CONDITIONS,
    MEMORY_S,
    bench,
    evaluate,
    figure,
    least_squares_bound,
    markdown,
)

__all__ = [
    "record_episode",
    "evaluate",
    "least_squares_bound",
    "bench",
    "diagnose",
    "loop_bench",
    "main",
    "ESTIMATOR_SET",
    "MEMORY_S",
    "CONDITIONS",
    "estimator_kwargs",
    "run_estimator",
    "markdown",
    "figure",
    "diagnose_markdown",
    "loop_probe_diagnostic",
    "loop_markdown",
]


def __getattr__(attr: str):
    # PredictiveFF_<estimator>: predictive_ff with that estimator, for leaderboard.cli (the
    # loop module makes the class; it is that module's attribute too, for pickle)
    if attr.startswith("PredictiveFF_"):
        from baselines.studies.estimator_bench import loop

        try:
            return getattr(loop, attr)
        except AttributeError:
            pass
    raise AttributeError(f"module {__name__!r} has no attribute {attr!r}")
