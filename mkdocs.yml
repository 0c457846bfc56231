# The documentation site: `pip install -e ".[docs]"`, then `mkdocs serve` (live preview)
# or `mkdocs build --strict --site-dir /tmp/site` (what .ci/run checks).
site_name: mjnav
site_description: A MuJoCo benchmark for learning-based navigation of a differential-drive robot
docs_dir: docs
# Run from the repository root: the snippets and the hooks read paths relative to it.
exclude_docs: |
  hooks/
# Broken links and anchors are warnings, which `mkdocs build --strict` turns into a failure.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

hooks:
  - docs/hooks/package_layout.py
  - docs/hooks/cli_reference.py
  - docs/hooks/results_images.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # tasks/, agents/, eval/ and assets/ are installed as mjnav.tasks, mjnav.agents,
          # mjnav.eval and mjnav.assets (pyproject.toml, package-dir): the package_layout
          # hook lays that tree out here, as symbolic links, for griffe's static analysis.
          paths: [build/docs-api]
          options:
            allow_inspection: false
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: false

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The environment: environment.md
  - Tiers and worlds: tiers.md
  - Reproducibility: reproducibility.md
  - Physics and LiDAR: physics.md
  - Agents and plug-ins: agents.md
  - Benchmark protocol: protocol.md
  - Results: results.md
  - Training the DQN: training.md
  - Workers and Ray: workers.md
  - Videos: videos.md
  - Reliability: reliability.md
  - Speed: speed.md
  - CLI reference: cli.md
  - API reference:
      - Overview: api/index.md
      - Environments: api/envs.md
      - Tiers and worlds: api/tiers.md
      - Agents: api/agents.md
      - Evaluation: api/eval.md
      - Task and observations: api/tasks.md
      - Training: api/training.md
  - Changelog: changelog.md
