# The documentation site: `make docs-site` (mkdocs build --strict into site/).
site_name: activemount
site_description: Symbolic-derivation toolkit with generated Numba kernels for active engine-mount systems
docs_dir: docs
site_dir: site
# API pages name a package; this hook lists its modules at build time (docs/_hooks/api.py).
hooks:
  - docs/_hooks/api.py
exclude_docs: |
  _hooks/
# written by `make docs` beside the report; the report is the page
not_in_nav: |
  tables/cases.md
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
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
          paths: [src, .]
          options:
            docstring_style: numpy
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Topology files: guide/topologies.md
      - Frequency domain: guide/frequency-domain.md
      - Control: guide/control.md
      - Adaptive control: guide/adaptive.md
      - Engine orders: guide/orders.md
      - Measured data: guide/measured.md
      - Sweeps: guide/sweeps.md
      - Design optimisation: guide/design.md
  - Commands:
      - commands/index.md
      - info: commands/info.md
      - response: commands/response.md
      - frf: commands/frf.md
      - control: commands/control.md
      - export: commands/export.md
      - derive: commands/derive.md
      - static: commands/static.md
      - simulate: commands/simulate.md
      - nlms: commands/nlms.md
      - runup: commands/runup.md
      - sweep: commands/sweep.md
      - plot: commands/plot.md
      - fit: commands/fit.md
      - identify-mount: commands/identify-mount.md
      - design: commands/design.md
      - cases: commands/cases.md
      - failure: commands/failure.md
      - reproduce: commands/reproduce.md
  - Architecture: architecture.md
  - Conventions: conventions.md
  - API reference:
      - api/index.md
      - Foundations: api/foundations.md
      - Kernels: api/kernels.md
      - Topologies: api/topologies.md
      - Plotting: api/plotting.md
      - Model: api/model.md
      - Control: api/control.md
      - Time domain: api/timedomain.md
      - Adaptive: api/adaptive.md
      - Orders: api/orders.md
      - Sweep: api/sweep.md
      - Measured: api/measured.md
      - Design: api/design.md
      - Studies: api/studies.md
      - CLI: api/cli.md
      - Derivation: api/derivation.md
  - Reproduction report: reproduction.md
  - Changelog: changelog.md
