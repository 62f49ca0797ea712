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
      - Measured, not adopted: notes/README.md
      - "A stop instead of a slow turning command": notes/creep_stop.md
      - "A speed ramp before the goal": notes/goal_slowdown.md
      - "A first-order filter on ORCA's output": notes/orca_output_filter.md
      - "ORCA's sidestep angle for dpf_plus": notes/orca_sidestep_angle.md
      - "A tie between ORCA's retreat and its sidestep": notes/orca_sidestep_tolerance.md
      - "ORCA's horizon against the walls": notes/orca_wall_horizon.md
      - "Variants screened and never shipped": notes/other_variants.md
      - "Switching only while stalled": notes/switch_when_stalled.md
      - "The bodies' contact density as the traffic cost": notes/traffic_contact_field.md
      - "Learnt turn points of the perceived bodies": notes/turn_memory.md
      - "Creeping instead of stopping while yielding": notes/yield_creep.md
      - "A yield that stands": notes/yield_stand.md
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
