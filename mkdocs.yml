site_name: dct
site_description: Platoon control over imperfect V2V radio — MARL learners, classical CACC controllers, SUMO and an MCAP run registry
docs_dir: docs
strict: true
exclude_docs: |
  /gen_recipe_ref.py
not_in_nav: |
  /results/ablation/table.md
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - search.highlight
    - content.code.copy
hooks:
  - docs/gen_recipe_ref.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            show_if_no_docstring: false
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      check_paths: true
  - mkdocs-click
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - The platoon model: concepts/platoon.md
      - The channel: concepts/channel.md
      - The methods: concepts/methods.md
      - Yardsticks and the bound: concepts/yardsticks.md
      - Graceful degradation: concepts/degradation.md
      - The registry and the MCAP log: concepts/registry.md
      - Foxglove: concepts/foxglove.md
      - Model choices: model-choices.md
  - How-tos:
      - Train a learner: how-to/train.md
      - The PettingZoo face: pettingzoo.md
      - Evaluate your own controller: how-to/own-controller.md
      - Sweep on Ray: how-to/ray.md
      - Reproduce the paper tables: how-to/paper-tables.md
  - Reference:
      - CLI: reference/cli.md
      - Python API: reference/api.md
      - Recipe fields: reference/recipe.md
      - Performance: reference/performance.md
      - Data: reference/data.md
      - Development: reference/development.md
  - Results:
      - results/README.md
      - Yardsticks (paper setting): results/yardsticks-paper/README.md
      - Yardsticks (quickstart episodes): results/yardsticks/README.md
      - Blackout suite: results/blackout/README.md
      - Regimes and radio weights: results/regimes/README.md
      - Every method on every regime: results/regimes-sweep/README.md
      - 1M sweep (paper budget): results/paper-1m-sweep/README.md
      - 300k fair comparison: results/fair/README.md
      - dct's DCT-MARL (residual): results/residual/README.md
      - Residual report: results/residual/report/README.md
      - Ablation: results/ablation/README.md
      - Checkpoint curves: results/checkpoints/README.md
      - Time to quality: results/time-to-quality/README.md
      - Tuning study: results/tuning/README.md
      - Quickstart and the discount study: results/quickstart/README.md
  - Changelog: changelog.md
