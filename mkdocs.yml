# The documentation site: `pip install -e ".[docs]"`, then `mkdocs serve` (live preview at http://127.0.0.1:8000)
# or `mkdocs build --strict` (what .ci/run runs: any warning, e.g. a broken link, fails the build).
site_name: rewarding_dino_gym
site_url: https://rewarding-dino.github.io/rewarding_dino_gym/
repo_url: https://github.com/rewarding-dino/rewarding_dino_gym
repo_name: rewarding-dino/rewarding_dino_gym
edit_uri: edit/main/docs/
site_description: Learned, language-conditioned image rewards (Rewarding DINO) as Gymnasium wrappers
docs_dir: docs
site_dir: build/site  # build/ is git-ignored
strict: true
validation:
  anchors: warn  # a link to a missing heading fails the strict build too
exclude_docs: |
  hooks.py
  __pycache__/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.suggest

hooks:
  - docs/hooks.py  # figures from the results folders, the CLI reference, the API index, the changelog

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/hooks.py:RstDocstrings
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_signature_annotations: true
            signature_crossrefs: true  # the annotations' names link to their entries
            separate_signature: true
            heading_level: 2

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.tabbed:
      alternate_style: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Gallery: gallery.md
  - Concepts:
      - Reward shaping (PBRS): concepts/pbrs.md
      - The reward model: concepts/model.md
      - Encoder weights (surrogate vs DINOv3): concepts/weights.md
      - What is safe to open: concepts/safety.md
  - Guides:
      - Meta-World: guides/metaworld.md
      - Choosing a head and an encoder: guides/choosing.md
      - Your own environment: guides/own-env.md
      - robosuite: guides/robosuite.md
      - Pick-cube (Franka): guides/pick-cube.md
      - Train a head: guides/train-a-head.md
      - Paper scale (Ray, torchrun): guides/paper-scale.md
      - Real DINOv3 on a GPU (runbook): guides/real-dinov3.md
  - Integrations:
      - Stable-Baselines3: integrations/sb3.md
      - CleanRL: integrations/cleanrl.md
      - Gymnasium vector envs: integrations/gymnasium-vector.md
      - TorchRL: integrations/torchrl.md
  - Results:
      - results/index.md
      - RL grid: results/rl-grid.md
      - Reward quality reports:
          - results/quality.md
          - rdino-surrogate-v2-s16d4-64m02-24task: results/heads/rdino-surrogate-v2-s16d4-64m02-24task.md
          - rdino-surrogate-v2-s16-64-24task: results/heads/rdino-surrogate-v2-s16-64-24task.md
          - rdino-surrogate-v2-s16-224-3task: results/heads/rdino-surrogate-v2-s16-224-3task.md
      - Benchmarks per CPU kind: results/benchmarks.md
  - FAQ and troubleshooting: faq.md
  - Reference:
      - Environments (ids): reference/envs.md
      - CLI (rdino): reference/cli.md
      - API:
          - reference/api/index.md
          - collect: reference/api/collect.md
          - features: reference/api/features.md
          - training: reference/api/training.md
          - evaluation: reference/api/evaluation.md
          - shaping: reference/api/shaping.md
          - tasks: reference/api/tasks.md
          - model: reference/api/model.md
          - hub: reference/api/hub.md
          - rendering: reference/api/rendering.md
          - common: reference/api/common.md
          - cli: reference/api/cli.md
          - top-level modules: reference/api/top-level.md
  - Changelog: changelog.md
  - Contributing to the docs: contributing.md
