# Hooks for your machine (`pre-commit install`); CI does not run them (it runs .ci/run).
# The ruff version is the one pinned in constraints.txt: keep the two in step.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff-check
      - id: ruff-format
  - repo: https://github.com/pre-commit/pre-commit-hooks
    rev: v5.0.0
    hooks:
      - id: end-of-file-fixer
      - id: trailing-whitespace
