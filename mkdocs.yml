site_name: asrn
site_description: "Adaptive Symmetric Reward Noising for reinforcement learning: API reference"
docs_dir: docs
site_dir: site
strict: true
theme:
  name: readthedocs
exclude_docs: |
  /results/
nav:
  - Home: index.md
  - API reference:
      - The scheme: api/scheme.md
      - Environments: api/envs.md
      - Learners: api/learners.md
      - Experiments: api/experiments.md
      - Sweeps: api/sweeps.md
      - Statistics: api/stats.md
      - Command line: api/cli.md
markdown_extensions:
  - admonition
  - toc:
      permalink: true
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
