"""The softcontact leaderboard: every policy x scenario x seed on both backends.

``softcontact-bench`` (:func:`leaderboard.cli.main`) runs it; :mod:`leaderboard.suite` says what
it runs. It may import ``softcontact_env``, ``baselines`` and ``agents``; none of them imports it.
"""
