# The documentation site: `make docs` draws the figures (docs/gen_figures.py), writes
# the CLI reference (docs/gen_cli.py) and builds into site/ with --strict. Everything
# builds offline (the README's study figures in docs/ are left out of the site).
# Formulas ($...$, $$...$$) become MathML at build time (docs/hooks/mathml.py, with
# latex2mathml), which browsers typeset natively: no script, no network.
site_name: stlopt
site_description: Signal Temporal Logic robustness (seven metrics) and STL-driven robot task optimisation
docs_dir: docs
site_dir: site
strict: true
# pages as page.html, not page/index.html: the site is opened from disk (site/index.html),
# where a link to a folder shows the folder's listing, not its index.html
use_directory_urls: false
extra_css:
  - stylesheets/code.css

theme:
  name: material
  font: false  # system fonts: no fetch at view time
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle: {icon: material/brightness-4, name: dark mode}
    - scheme: slate
      primary: indigo
      toggle: {icon: material/brightness-7, name: light mode}

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guide:
      - The specification language: specification.md
      - Metrics: metrics.md
      - Tasks and environments: tasks.md
      - Optimisers: optimizers.md
      - Studies, the store and the report: studies.md
      - Online monitoring: monitoring.md
      - Robot logs: logs.md
      - stlpy's scenarios: stlpy.md
  - Reference:
      - Semantics of the metrics: semantics.md
      - Semantics conventions and costs: conventions.md
      - Command line: cli.md
      - Python API: api.md
      - Measured performance: performance.md
      - Status and layout: project.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

exclude_docs: |
  gen_*.py
  /hooks/
  paper-study-*.png

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_symbol_type_heading: true
            members_order: source
            heading_level: 3
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            filters: ["!^_"]
            merge_init_into_class: true

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.arithmatex:  # keeps the TeX from Markdown; the hook converts it
      generic: true

hooks:
  - docs/hooks/mathml.py
