# The docs site: python -m mkdocs build --strict --site-dir DIR (pip install -e ".[docs]"); .ci/run builds it.
site_name: hydro_gym
site_description: A hydraulic speed drive as a reinforcement-learning benchmark (Gymnasium), with PID, LQI, MPC and RL
docs_dir: docs
theme:
  name: readthedocs
exclude_docs: |
  *.py
nav:
  - Home: index.md
  - The env: env.md
  - The benchmark: benchmark.md
  - Baselines: baselines.md
  - Agents: agents.md
  - The plant model: MODEL.md
  - The MPC: MPC.md
  - The state estimator: ESTIMATOR.md
  - Paper figures: PAPER_FIGURES.md
  - rl-zoo3 and Ray Tune: ZOO_AND_SWEEPS.md
  - History: HISTORY.md
  - Changelog: changelog.md
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - autorefs
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            docstring_options:
              # the env's keywords reach it through **kwargs (TaskConfig holds their types): not an error
              warn_unknown_params: false
              warn_missing_types: false
            extensions:
              - docs/griffe_roles.py:SphinxRolesAsCode
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            heading_level: 2
            merge_init_into_class: true
