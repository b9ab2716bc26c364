# The documentation site: the guide pages of docs/ and the API reference from the
# docstrings. Built in CI with warnings as errors:
#   .venv/bin/pip install -q -e '.[docs]' && .venv/bin/mkdocs build --strict --site-dir /tmp/site
site_name: robotmaze
site_description: Implicit vs explicit memory of a reservoir-driven robot in a physically simulated 8-maze
docs_dir: docs
exclude_docs: |
  _hooks/
# Figures and pages elsewhere in the repository that the guide links to; known docstring
# warnings (each named in the file).
hooks:
  - docs/_hooks/repository_files.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # Parameters documented together ("robot, seed:") and **kwargs without an
            # annotation are fine to read; they are not errors of the docs.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_if_no_docstring: false
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2

nav:
  - Home: index.md
  - Guide:
      - The study: study.md
      - The command line: command-line.md
      - Scripting: scripting.md
      - Recordings: recordings.md
      - Swapping the robot: robots.md
      - "Experiment 1": experiment1.md
      - The blended target: implicit-memory.md
      - Inside the reservoir: reservoir-analysis.md
      - "Experiment 2": experiment2.md
      - "Experiment 3": experiment3.md
      - Robustness: robustness.md
      - Any body: bodies.md
      - Speed: speed.md
      - Running on a cluster: cluster.md
      - Bad input: bad-input.md
      - Reproducibility: reproducibility.md
      - Layout: layout.md
      - Releasing: releasing.md
  - API reference:
      - The scripting API: api/robotmaze.md
      - Base modules: api/base.md
      - World: api/world.md
      - Reservoir: api/reservoir.md
      - Control: api/control.md
      - Learning: api/learning.md
      - Analysis: api/analysis.md
      - Recording: api/recording.md
      - Experiments: api/experiments.md
      - Command line: api/cli.md
      - Gymnasium: api/gym_env.md
