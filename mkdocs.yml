site_name: jaxpd
site_description: A JAX-vectorised, differentiable peridynamic simulator of cell death and tissue shrinkage
docs_dir: docs
# docs/hooks/ holds build code, not pages
exclude_docs: |
  /hooks/
hooks:
  - docs/hooks/repo_files.py  # serves benchmarks/results/*.png and notebooks/*.ipynb from where they are

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:  # the README's tables, included where the site needs them (one source)
      base_path: !relative $config_dir
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: null  # the docstrings are prose with Sphinx roles, not Google/NumPy sections
            extensions:
              - docs/hooks/sphinx_roles.py:SphinxRoles
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            heading_level: 2

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - The model: model.md
  - Architecture: architecture.md
  - Results:
      - Accuracy: accuracy.md
      - Speed: speed.md
      - Batched studies and Sobol: studies.md
      - Your own study: own_study.md
      - Your own tissue: own_tissue.md
      - "The paper's next questions": mechanisms_study.md
      - Adaptive Sobol: adaptive_sobol.md
      - Emulated Sobol and DGSM: emulation.md
      - Fidelity to the paper: fidelity.md
      - Figures: figures.md
      - Derivatives and calibration: calibration.md
      - Posterior: posterior.md
  - On a cluster: cluster.md
  - Development: development.md
  - API reference:
      - jaxpd: api/index.md
      - jaxpd.model: api/model.md
      - jaxpd.solve: api/solve.md
      - jaxpd.studies: api/studies.md
      - jaxpd.inference: api/inference.md
      - jaxpd.figures: api/figures.md
      - jaxpd.cli and helpers: api/cli.md
