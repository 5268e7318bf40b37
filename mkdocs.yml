site_name: gaitgeo
site_description: Smooth, energy-saving robot gaits as geodesics of the kinetic-energy metric, in JAX.
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  backtraces/
  repro/
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - pymdownx.details
  - pymdownx.superfences
  - toc:
      permalink: true
plugins:
  - search
  - autorefs
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            docstring_style: google
            merge_init_into_class: true
            show_signature_annotations: false
            filters: ["!^_"]
            relative_crossrefs: true
            scoped_crossrefs: true
nav:
  - Getting started: index.md
  - The paper, reproduced: paper.md
  - How far from optimal?: optimality.md
  - Planning, dynamics and effort: planning.md
  - Sweeps: sweeps.md
  - Design studies: design-studies.md
  - URDF robots: urdf.md
  - Ground clearance: clearance.md
  - Walking: walking.md
  - The methods: methods.md
  - Benchmarks: benchmarks.md
  - Known limits: limits.md
  - Architecture: DESIGN.md
  - API:
      - gaitgeo: api/index.md
      - gaitgeo.models: api/models.md
      - gaitgeo.optimal: api/optimal.md
      - gaitgeo.design: api/design.md
      - gaitgeo.gait and gaitgeo.paper: api/gait-and-paper.md
