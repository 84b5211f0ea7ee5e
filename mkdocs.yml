# The documentation site: `bash scripts/docs.sh` builds it (mkdocs build --strict) and checks
# it in headless Chromium; `bash scripts/setup.sh docs` installs what it needs.
site_name: advantage-updating
site_description: >-
  Baird's advantage updating (1994) next to Q-learning on the paper's exact LQR benchmark,
  with a Rust core: the paper reproduced, n-dimensional systems, gymnasium envs,
  stable-baselines3 and deep advantage updating.
docs_dir: docs
site_dir: site
# Not pages: the hooks, and the staging folders a running `reproduce` leaves.
exclude_docs: |
  hooks/
  .reproduce-*/
  **/.reproduce-*/

# Strict: a link to a missing page or anchor, or a page left out of the nav, fails the build.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  # No web fonts: the site must work offline (system fonts, Material's bundled icons).
  font: false
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - search.suggest
    - search.highlight
    - content.code.copy
    - toc.follow
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      primary: indigo
      accent: deep orange
      toggle:
        icon: material/weather-night
        name: Dark theme
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      primary: indigo
      accent: deep orange
      toggle:
        icon: material/weather-sunny
        name: Light theme

hooks:
  - docs/hooks/mathjax.py
  - docs/hooks/cli.py

plugins:
  - search
  - mkdocs-jupyter:
      # The notebooks' outputs are shown as stored; they are executed by nbmake in the tests.
      execute: false
      include: ["notebooks/*.ipynb"]
      include_source: true
      include_requirejs: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [python]
          options:
            extensions:
              - docs/hooks/griffe_stub_overloads.py:StubOverloads
            # Read the compiled core from its stub (_core.pyi), not by importing it.
            allow_inspection: false
            docstring_style: google
            docstring_options:
              # The docstrings document grouped arguments ("dt, gamma: ..."): not an error.
              warn_unknown_params: false
              warn_missing_types: false
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: true
            heading_level: 2
            merge_init_into_class: true
            docstring_section_style: list
            show_symbol_type_heading: true
            show_symbol_type_toc: true

markdown_extensions:
  - abbr
  - admonition
  - attr_list
  - md_in_html
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [docs]
      check_paths: true

extra_css:
  - stylesheets/extra.css
extra_javascript:
  - javascripts/mathjax-config.js
  # Copied at build time by docs/hooks/mathjax.py from the `mathjax` package (docs extra):
  # no CDN at view time.
  - javascripts/mathjax/tex-svg.js

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The paper and its reproduction: paper.md
  - Environments: environments.md
  - Learners: learners.md
  - Beyond the paper: beyond.md
  - Residual algorithms: residual.md
  - Deep advantage updating: deep.md
  - Notebooks:
      - notebooks/index.md
      - Reproducing Baird (1994): notebooks/01_reproduce_baird_1994.ipynb
      - Stable-baselines3 on the LQR: notebooks/02_stable_baselines3.ipynb
      - Deep advantage updating: notebooks/03_deep_advantage_updating.ipynb
      - Beyond the paper: notebooks/04_beyond_the_paper.ipynb
  - Command line: cli.md
  - Benchmarks: benchmarks.md
  - Design: design.md
  - Testing: testing.md
  - API reference:
      - api/index.md
      - Systems and solutions: api/systems.md
      - Learners: api/learners.md
      - Environments: api/environments.md
      - stable-baselines3: api/sb3.md
      - Deep advantage updating: api/dau.md
      - Wrappers: api/wrappers.md
      - Experiments: api/experiments.md
      - Reproduction, lq, deep: api/runs.md
      - Mean field: api/meanfield.md
      - Plotting and the CLI: api/plotting.md
  - Results (raw reports):
      - Default reproduction: results/report.md
      - Full reproduction: results-full/report.md
      - n-dimensional systems: results-lq/lq.md
      - n-dimensional systems, full: results-lq-full/lq.md
      - Deep dt sweep: results-deep/deep.md
  - Changelog: changelog.md
