"""``softcontact-dataset``: a reference policy's episodes as a Minari dataset (offline RL,
imitation learning). Needs the ``offline`` extra (``pip install "softcontact[offline]"``).

.. code-block:: console

    softcontact-dataset --env SoftContact/PulsatingMembrane-v0 --policy adaptive_rls \\
        --episodes 20 --backend reduced
    # -> softcontact/PulsatingMembrane/adaptive_rls-v0 in $MINARI_DATASETS_PATH
    python -c "import minari; print(minari.load_dataset('softcontact/PulsatingMembrane/adaptive_rls-v0'))"

The recorder itself is :func:`softcontact_env.tools.dataset.record_dataset` (any policy).
"""

from __future__ import annotations

import os
import sys

from baselines.policies import POLICIES, make_policy

__all__ = ["main", "default_dataset_id"]


def default_dataset_id(env_id: str, policy: str) -> str:
    """``softcontact/<env name>/<policy>-v0`` for ``SoftContact/<env name>-v0``."""
    name = env_id.split("/")[-1].rsplit("-v", 1)[0]
    return f"softcontact/{name}/{policy}-v0"


def main(argv: list[str] | None = None) -> int:
    import softcontact_env
    from softcontact_env.tools.helptext import parser_for

    parser = parser_for("softcontact-dataset", __doc__)
    parser.add_argument("--env", default="SoftContact/PulsatingMembrane-v0", help="registered ID")
    parser.add_argument("--policy", default="adaptive_rls", choices=sorted(POLICIES))
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0, help="reset seed of the first episode")
    parser.add_argument("--backend", default="reduced", choices=("reduced", "pybullet"))
    parser.add_argument("--duration-s", type=float, default=None, help="episode length, s")
    parser.add_argument("--dataset-id", default=None, help="default softcontact/<env>/<policy>-v0")
    parser.add_argument(
        "--path", default=None, help="datasets folder (default $MINARI_DATASETS_PATH)"
    )
    parser.add_argument("--author", default=None, help="recorded in the dataset's metadata")
    parser.add_argument("--author-email", default=None)
    parser.add_argument(
        "--code-permalink", default=None, help="link to the code version that recorded it"
    )
    args = parser.parse_args(argv)
    try:
        import minari  # noqa: F401
    except ImportError:
        print(
            'softcontact-dataset: needs minari: pip install "softcontact[offline]"', file=sys.stderr
        )
        return 2
    from softcontact_env.tools.dataset import record_dataset

    if args.env not in softcontact_env.ENV_IDS:
        print(
            f"softcontact-dataset: --env={args.env!r}: one of {softcontact_env.ENV_IDS}",
            file=sys.stderr,
        )
        return 2
    if args.path is not None:
        os.environ["MINARI_DATASETS_PATH"] = args.path  # where minari writes (CLI process only)
    kwargs = {"backend": args.backend, "action_mode": POLICIES[args.policy].action_mode}
    if args.duration_s is not None:
        kwargs["duration_s"] = args.duration_s
    dataset_id = args.dataset_id or default_dataset_id(args.env, args.policy)
    try:
        ds = record_dataset(
            dataset_id,
            args.env,
            lambda env: make_policy(args.policy, env),
            n_episodes=args.episodes,
            seed=args.seed,
            env_kwargs=kwargs,
            algorithm_name=args.policy,
            author=args.author,
            author_email=args.author_email,
            code_permalink=args.code_permalink,
        )
    except ValueError as exc:
        print(f"softcontact-dataset: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {ds.total_episodes} episodes, {ds.total_steps} steps -> {dataset_id}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
