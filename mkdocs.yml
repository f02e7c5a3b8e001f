# The documentation site: `pip install -e '.[docs]'`, then `mkdocs build --strict` (into site/) or
# `mkdocs serve`. tests/test_docs_build.py builds it and fails on any warning.
site_name: svmpc
site_description: "Safety Value MPC: MPC with a Hamilton-Jacobi safety value function as terminal constraint"
docs_dir: docs
site_dir: site
theme:
  name: mkdocs

# The user guide: one line per page (edit freely; a page left out is only reported as INFO).
nav:
  - Home: index.md
  - Getting started: getting_started.md
  - User guide:
      - Your own system: custom_systems.md
      - Arms from their URDF: arms.md
      - Arm geometry: arm_geometry.md
      - 3-D replays: arm_replay.md
      - Tasks and planners: tasks.md
      - Safety filters: compare.md
      - Verification: verification.md
      - Grid values: value_function.md
      - Learned values: learned_value.md
      - Scaling out: scale.md
      - Performance: performance.md
      - Artifact formats: artifacts.md
  - Results: results.md
  - Reference:
      - The control layer: control.md
      - The paper's iiwa arm: kuka.md
      - Limits: limits.md
      - The stack and its pins: stack.md
      - The stress suite's table: tasks_stress_dubins_table.md
      - Contributing: contributing.md
  # Generated from the docstrings: each page is one `::: svmpc.<subpackage>` directive.
  - API reference:
      - api/svmpc.md
      - api/config.md
      - api/systems.md
      - api/geometry.md
      - api/scenarios.md
      - api/safety.md
      - api/control.md
      - api/simulation.md
      - api/tasks.md
      - api/execution.md
      - api/studies.md
      - api/plots.md
      - api/cli.md

validation:
  nav:
    omitted_files: info
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_submodules: true      # a subpackage's page documents every module in it
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            docstring_style: google
