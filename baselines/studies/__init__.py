"""Studies built on the reference policies: ``repro`` (the paper's experiments),
``estimator_bench`` (the estimators on recorded episodes), ``error_budget`` (where a
policy's force error comes from), ``ff_diagnostics`` (the motion feed-forward's terms)."""
