"""``python -m softcontact_env.perf``: the project's performance figures.

The command the docs and CI name; the code is :mod:`softcontact_env.tools.perf`.
"""

from softcontact_env.tools.perf import main

if __name__ == "__main__":
    raise SystemExit(main())
