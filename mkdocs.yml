# The documentation site: `mkdocs build --strict` (tests/test_docs.py runs it in the test
# suite, so CI fails on a broken link, anchor, nav entry or API reference);
# `mkdocs serve` to read it locally. Why MkDocs: docs/index.md, "How this site is built".
site_name: Object impedance control on Drake
site_description: >-
  The object impedance controller of Platt, Abdallah and Wampler (two arms holding one
  object) on Drake's systems framework: the reproduction of Section VII and beyond.
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false   # the built site also reads from the file system (file://)

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: indigo

exclude_docs: |
  gen_reference.py
  __pycache__/

validation:
  nav:
    # A page outside the nav is reported, not fatal (a page being written by one engineer
    # must not break everyone's build); a nav entry or a link to a missing page is fatal.
    omitted_files: info
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

plugins:
  - search
  - mkdocs-jupyter:
      execute: false         # tests/test_notebook.py executes it; the page shows its code
      include_source: true
      cache: false           # no .cache/ folder in the checkout
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]         # read statically by griffe: no import of pydrake or numba
          options:
            docstring_style: null      # the docstrings are prose, not Google/NumPy sections
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            show_signature_annotations: true
            separate_signature: false

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorial notebook: tutorial.ipynb
  - Use from Python: use-from-python.md
  - Scenarios: scenarios.md
  - Architecture: architecture.md
  - Reproducing Section VII: reproduction.md
  - Robots: robots.md
  - Contact: contact.md
  - Faults and robustness: faults.md
  - Estimators: estimators.md
  - Performance: performance.md
  - Other controllers on J~: controllers.md
  - The controller on a robot's wire: wire.md
  - Reference:
      - Scenario fields: reference/scenario-fields.md
      - Log and summary keys: reference/log-keys.md
      - "API: diagrams": reference/api-diagrams.md
      - "API: systems": reference/api-systems.md
      - "API: systems.math and systems.multibody": reference/api-math.md
