site_name: swingup
site_description: Trajectory optimisation and model-predictive control (DDP, iLQR, MPPI) for underactuated robots, in JAX
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Systems: systems.md
  - Your own system: own-system.md
  - Solvers:
      - DDP and iLQR: ddp.md
      - MPPI: mppi.md
  - MPC and real-time use: mpc.md
  - Configuration: configuration.md
  - Robustness and sweeps: robustness.md
  - Reproducing the paper: reproduce.md
  - Gymnasium environments: gymnasium.md
  - MuJoCo: mujoco.md
  - Benchmarks: benchmarks.md
  - The model: model.md
  - API reference:
      - Overview: api/index.md
      - Systems: api/systems.md
      - Costs and problems: api/problem.md
      - Solvers: api/solvers.md
      - Control: api/control.md
      - Closed loop and metrics: api/simulation.md
      - MuJoCo: api/mujoco.md
      - Application: api/app.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

extra_javascript:
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

exclude_docs: |
  make_figures.py
