site_name: remus_jax
site_description: Differentiable JAX dynamics of the REMUS 100 AUV in ocean current
repo_name: remus_jax
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Theory: theory.md
  - Architecture: architecture.md
  - Usage: usage.md
  - Tutorial: tutorial.md
  - Rudder design: design.md
  - Continuation: continuation.md
  - Manoeuvres: manoeuvres.md
  - Phase portraits and currents: portraits.md
  - Currents in time and space: currents.md
  - Monte Carlo of currents: montecarlo.md
  - Autopilot and path following: control.md
  - Co-design of rudder and autopilot: codesign.md
  - Six degrees of freedom: sixdof.md
  - Identification from logged runs: identification.md
  - Reproducing the paper: reproduce.md
  - Validation report: validation.md
  - Performance: performance.md
  - API reference:
      - Vehicles and vehicle files: api/vehicles.md
      - The compiled model and the vector fields: api/model.md
      - Currents: api/currents.md
      - Stability and equilibria: api/stability.md
      - Integration: api/integration.md
      - Phase portraits: api/portraits.md
      - Rudder design: api/design.md
      - Continuation: api/continuation.md
      - Manoeuvres: api/manoeuvres.md
      - Monte Carlo of currents: api/montecarlo.md
      - Autopilot and path following: api/control.md
      - Co-design of rudder and autopilot: api/codesign.md
      - Six degrees of freedom: api/sixdof.md
      - Identification: api/identification.md
      - Errors and settings: api/errors.md
      - Figures and reproduction: api/figures.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
markdown_extensions:
  - admonition
  - pymdownx.superfences
  - tables
