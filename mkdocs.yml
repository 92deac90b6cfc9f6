# The documentation site: `make docs` (mkdocs build --strict --site-dir site).
# The pages are docs/*.md; README.md, LEADERBOARD.md, CHANGELOG.md and CONTRIBUTING.md stay at
# the root and are rendered by docs/hooks/root_files.py; docs/api/*.md are generated from the
# numpy docstrings by mkdocstrings.
site_name: softcontact
site_description: A Gymnasium benchmark for robot force control on soft, moving tissue.
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: light mode

hooks:
  - docs/hooks/root_files.py

# the hooks (docs/hooks/: the mkdocs hook, the griffe extension) are code, not pages
exclude_docs: |
  /hooks/

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/hooks/runtime_docstrings.py:RuntimeDocstrings
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Environments: environments.md
  - Physics: physics.md
  - Tissue: tissue.md
  - The reference method: reference-method.md
  - Agents:
      - Training and tools: agents.md
      - Why they do not learn yet: agents-diagnosis.md
  - Leaderboard:
      - How it works: leaderboard.md
      - The tables: leaderboard-table.md
      - The full budget: leaderboard/full.md
      - The two-pass track: leaderboard/two_pass.md
      - "The two-pass protocol: palpate, then track": two_pass.md
  - The paper, reproduced: paper.md
  - Studies: studies.md
  - Performance: performance.md
  - Development: development.md
  - Contributing: contributing.md
  - Changelog: changelog.md
  - API reference:
      - softcontact_env.envs: api/envs.md
      - softcontact_env.config: api/config.md
      - softcontact_env.rollout: api/rollout.md
      - baselines.policies: api/policies.md
      - baselines.estimators: api/estimators.md
      - baselines.mapping: api/mapping.md
      - baselines.stability: api/stability.md
      - baselines.scheduling: api/scheduling.md
      - agents.policy: api/agents-policy.md
      - agents.optimize: api/agents-optimize.md
      - agents.features: api/agents-features.md
      - agents.integrator: api/agents-integrator.md
      - leaderboard.score: api/score.md
