site_name: dpf_gym
site_description: >-
  A Gymnasium benchmark for mobile-robot path planning among moving obstacles, built around
  the Dynamic Dijkstra-Potential Field method (Dynamic D-PF).
docs_dir: docs
exclude_docs: |
  hooks/
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest

hooks:
  - docs/hooks/generate.py

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Environments: environments.md
  - Worlds from files: worlds.md
  - Agents: agents.md
  - Evaluation protocol: protocol.md
  - Results: results/index.md
  - Sweeps: sweeps.md
  - RL baselines: rl.md
  - Speed: speed.md
  - Command line: cli.md
  - Design: design.md
  - Tuning:
      - dpf_plus: tuning_dpf_plus.md
      - Baselines: tuning_baselines.md
  - API reference: api.md
  - Changelog: changelog.md

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            docstring_options:
              # several parameters described on one line ("x, y: ...") read as one name
              warn_unknown_params: false
              warn_missing_types: false
            show_root_heading: true
            show_source: false
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2

validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
