# The documentation site: `pip install -e ".[docs]" && mkdocs serve` (or `mkdocs build --strict`,
# as CI does). Every page under docs/ is in the nav below (tests/docs/test_pages.py checks it).
site_name: wave-preview-nmpc
site_description: >-
  Co-simulation (FMI 2.0, pythonfmu + FMPy) of a BlueROV2 Heavy tracking a trajectory in ocean
  waves with deterministic sea wave prediction and NMPC.
docs_dir: docs
exclude_docs: |
  *.py
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.highlight

nav:
  - Home: index.md
  - How to:
      - guide/index.md
      - guide/install.md
      - guide/scenarios.md
      - guide/mission-and-overrides.md
      - guide/studies.md
      - guide/python-api.md
      - guide/own-controller.md
      - guide/look-and-compare.md
      - guide/own-sea.md
      - guide/own-seas-study.md
      - guide/command-line.md
  - FMUs in other tools:
      - fmi/index.md
      - fmi/fmpy.md
      - fmi/ssp.md
      - fmi/libcosim.md
      - fmi/c-host.md
      - fmi/jacobi.md
      - fmi/omsimulator.md
      - fmi/checker.md
      - fmi/nmpc-solver.md
  - Results:
      - results.md
      - prediction.md
      - speed.md
  - Reference:
      - architecture.md
      - reference/scenario.md
      - reference/fmus.md
      - reference/api.md
      - reference/data.md
      - choices.md
      - reliability.md
      - known-issues.md
  - changelog.md

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            extensions:
              - docs/griffe_roles.py:SphinxRoles
            show_source: false
            show_root_heading: true
            heading_level: 2
            docstring_style: google

# A link to a page or anchor that does not exist, or a page left out of the nav, fails the
# strict build.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
