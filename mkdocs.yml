# The documentation site: `make docs` builds it strictly into site/ (every link and anchor
# must resolve); `mkdocs serve` shows it while you write. Pages are docs/*.md.
site_name: rlpilot
site_description: A reinforcement-learning flight controller you can fly in the loop
repo_name: rlpilot
docs_dir: docs
site_dir: site
strict: true
not_in_nav: |
  seeds/README.md
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            show_source: false
            docstring_style: sphinx
            show_root_heading: true
            members_order: source
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Flying from a ground station: ground-station.md
  - Models:
      - Pure pitch: pitch.md
      - Longitudinal: longitudinal.md
      - Six degrees of freedom (JSBSim): sixdof.md
  - Training and tuning: training.md
  - Evaluation: evaluation.md
  - Monte-Carlo: montecarlo.md
  - Results: results.md
  - Export:
      - ONNX: export.md
      - C for a flight computer: c_export.md
  - Rerun traces: viz.md
  - The wire contract: wire.md
  - Design: design.md
  - The thesis reproduced: thesis.md
  - Agents compared: algos.md
  - Experiments log: experiments.md
  - API reference: api.md
