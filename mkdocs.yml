site_name: jaxik
site_description: Differentiable, JIT-compiled inverse kinematics in JAX
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            members_order: source
            docstring_style: google
            show_signature_annotations: true
            separate_signature: true
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The model: model.md
  - Your own robot: robots.md
  - Skeletons: skeleton.md
  - Solvers: solvers.md
  - Vocabulary: vocabulary.md
  - Batching, devices and speed: performance.md
  - Differentiable IK: differentiable.md
  - Experiments:
      - The sweep: sweep.md
      - Animation and tracking: motion.md
      - The interactive viewer: viewer.md
      - Results folders and exit codes: results.md
  - Writing your own solver: custom-solver.md
  - API reference:
      - api/index.md
      - The arm: api/arm.md
      - The skeleton: api/skeleton.md
      - Forward kinematics: api/kinematics.md
      - Jacobians: api/jacobian.md
      - Joint limits: api/limits.md
      - Sampling: api/sample.md
      - Solving: api/solve.md
      - Solution: api/solution.md
      - Solvers: api/solvers.md
      - Motion: api/motion.md
      - Viewer: api/viewer.md
  - Development: development.md
