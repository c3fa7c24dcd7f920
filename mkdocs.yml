site_name: cfdem_collapse
site_description: Immersed granular column collapses on LIGGGHTS, OpenFOAM and CFDEMcoupling, after Jing et al. (2019)
docs_dir: docs
exclude_docs: |
  hooks.py
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
hooks:
  - docs/hooks.py
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            show_source: false
            show_root_heading: true
            members_order: source
            docstring_section_style: list
validation:
  links:
    absolute_links: warn
    unrecognized_links: warn
    anchors: warn
nav:
  - Getting started: index.md
  - Scenes:
      - What a scene gets, and why: scenes.md
      - Scene fields: reference/scene-fields.md
  - Running:
      - Command line: reference/cli.md
      - Engines and the case folder: engines.md
      - When a run fails: reliability.md
      - Output and figures: output.md
      - Studies, local and on Slurm: studies.md
  - The built-in coupler:
      - Equations and verification: coupler.md
      - Against cfdemSolverPiso: validation.md
  - Results:
      - What accuracy costs: accuracy.md
      - Committed studies:
          - results/index.md
          - FM-r30: results/FM-r30.md
          - IM-r30: results/IM-r30.md
          - accuracy_cost_free-fall: results/accuracy_cost_free-fall.md
          - accuracy_cost_inertial: results/accuracy_cost_inertial.md
          - accuracy_cost_viscous: results/accuracy_cost_viscous.md
          - stiffness: results/stiffness.md
          - regime_signatures: results/regime_signatures.md
          - similarity: results/similarity.md
          - packing_density: results/packing_density.md
          - model_type: results/model_type.md
          - buoyancy: results/buoyancy.md
          - engines: results/engines.md
          - drift_width: results/drift_width.md
          - drift_packing: results/drift_packing.md
          - drift_base: results/drift_base.md
          - drift_size: results/drift_size.md
          - drift_walls: results/drift_walls.md
          - drift_gate: results/drift_gate.md
          - drift_seeds: results/drift_seeds.md
          - packing_range: results/packing_range.md
          - packing_targets: results/packing_targets.md
          - rondon2011: results/rondon2011.md
          - rondon2011_liquid: results/rondon2011_liquid.md
          - convergence_free-fall: results/convergence_free-fall.md
          - convergence_free-fall_soft: results/convergence_free-fall_soft.md
          - convergence_inertial_soft: results/convergence_inertial_soft.md
  - Benchmarks: benchmarks.md
  - Contributing: contributing.md
  - API: api.md
  - Changelog: changelog.md
extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js
