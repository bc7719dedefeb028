site_name: softfmu
site_description: Soft-robot models and the Slotine–Li adaptive controller as FMI 2.0 co-simulation FMUs
docs_dir: docs
site_dir: build/site
theme:
  name: mkdocs
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Model: model.md
  - FMUs: fmus.md
  - Native FMUs: native.md
  - Co-simulation and SSP: cosim.md
  - Scenarios and control: scenarios.md
  - Figures: figures.md
  - Campaigns: campaigns.md
  - Performance: performance.md
  - Deviations from the paper: deviations.md
  - Python API: api.md
  - Numerics: numerics.md
  - Importers: importers.md
  - Command line: cli.md
  - Reliability: reliability.md
  - Examples: examples.md
  - Testing: testing.md
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
