# The bladejax documentation site: `mkdocs build --strict` (checked by tests/test_docs.py; the
# tutorials are rendered, not run). `BLADEJAX_DOCS_EXECUTE=true mkdocs build` runs them too.
site_name: bladejax
site_description: Batched JAX simulation of cracked, mistuned bladed disks with tenon friction and shroud contact
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false            # no web fonts: nothing fetched at build or view time but MathJax
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    scheme: default

exclude_docs: |
  /_hooks.py
  /tutorials/*.ipynb

hooks:
  - docs/_hooks.py       # adds REPRODUCTION.md, STUDIES.md, benchmarks/RESULTS.md and LOG.md as pages

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

extra_javascript:
  - javascripts/mathjax.js
  # loaded by the reader's browser when a page is viewed; the build needs no network
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocs-jupyter:
      include: ["tutorials/*.py"]
      execute: !ENV [BLADEJAX_DOCS_EXECUTE, false]
      allow_errors: false
      include_source: true
      cache: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_bases: false
            members_order: source
            show_if_no_docstring: true
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Model: model.md
  - Solving, cores and speed: solving.md
  - Command line: cli.md
  - How-to:
      - Sweeps: how-to/sweeps.md
      - Monte Carlo and POD: how-to/montecarlo.md
      - Sensors: how-to/sensors.md
      - Identify the cracked blade: identification.md
      - Resuming and faults: how-to/resuming.md
      - Every core, Dask, a GPU: how-to/scale.md
      - Reading results with xarray: how-to/xarray.md
  - Tutorials:
      - The paper's standard case: tutorials/standard_case.py
      - Depth × location sweep with xarray: tutorials/sweep_xarray.py
      - A small POD study: tutorials/pod_study.py
  - Verification: verification.md
  - Accuracy:
      - Regularisation and tolerances: regularisation.md
      - Harmonic balance: harmonic_balance.md
  - Reliability: reliability.md
  - Performance: performance.md
  - Reproduction of the paper: reproduction.md
  - Studies: studies.md
  - API reference:
      - api/index.md
      - Parameters and model choices: api/parameters.md
      - Mechanics and equations: api/mechanics.md
      - Solving one case: api/solve.md
      - Studies and results: api/studies.md
      - Sensors and POD: api/sensors.md
      - Scale and caches: api/scale.md
  - Architecture: architecture.md
  - Benchmark results: benchmarks.md
  - Benchmark log (history): benchmarks-log.md
