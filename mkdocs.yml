site_name: asrn
site_description: "Adaptive Symmetric Reward Noising for reinforcement learning: user guide and reference"
docs_dir: docs
site_dir: site
strict: true
# Plain file names (page.html, not page/): the built site reads the same from a file:// path.
use_directory_urls: false
theme:
  name: material
  font: false          # the system's fonts: no font is fetched when a page is viewed
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      accent: indigo
exclude_docs: |
  /_hooks/
  /rst_roles.py
  /results/**
  !/results/**/
  !/results/**/*.png
extra_css:
  - assets/extra.css
hooks:
  - docs/_hooks/math.py
  - docs/_hooks/cli_reference.py
  - docs/_hooks/suite_tasks.py
nav:
  - Home: index.md
  - Guide:
      - Install and first run: guide/install.md
      - The idea: guide/idea.md
      - ASRN in your own learner: guide/own-learner.md
      - Gymnasium: guide/gymnasium.md
      - Stable-Baselines3: guide/sb3.md
      - Reproducing the paper: guide/reproduce.md
      - Studies beyond the paper: guide/studies.md
      - Rebooted ASRN: guide/rebooted.md
      - "The manipulative consultant": guide/consultant.md
      - Driving: guide/drive.md
      - The JAX engine: guide/jax.md
      - Does ASRN help on standard tasks?: guide/suite.md
      - Sweeps, locally and on Ray: guide/sweeps.md
      - Determinism and data guarantees: guide/guarantees.md
      - Speed: guide/speed.md
      - Troubleshooting: guide/troubleshooting.md
  - Reference:
      - Command-line conventions: reference/conventions.md
      - Command line (generated): reference/cli.md
      - The scheme: api/scheme.md
      - Environments: api/envs.md
      - Learners: api/learners.md
      - The JAX engine: api/jax.md
      - Experiments: api/experiments.md
      - Sweeps: api/sweeps.md
      - Statistics: api/stats.md
      - Command-line modules: api/cli.md
  - Changelog: changelog.md
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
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
          paths: [src]
          options:
            docstring_style: google
            members_order: source
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_if_no_docstring: false
            heading_level: 2
            filters: ["!^_"]
            show_submodules: false
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            extensions:
              - docs/rst_roles.py
              - docs/_hooks/literal_defaults.py
