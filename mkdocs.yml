site_name: gaitsynth
site_description: Controllability-based synthesis of robust walking-robot controllers
repo_url: https://github.com/gaitsynth/gaitsynth
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
hooks:
  - docs/hooks.py
nav:
  - Home: index.md
  - Concepts: concepts.md
  - Tutorials:
      - "Regions of the IP and the LIP": tutorials/regions.md
      - "A model of your own: the SLIP": tutorials/slip.md
      - "Designing a Ranger controller": tutorials/ranger.md
      - "The 3D IP and the two-step MPC": tutorials/ip3d.md
  - "Writing a model": models.md
  - Command line: cli.md
  - Errors: errors.md
  - Architecture: architecture.md
  - API reference:
      - "gs (the main path)": api/index.md
      - "gs.models": api/models.md
      - "gs.regions": api/regions.md
      - "gs.synthesis": api/synthesis.md
      - "gs.mpc": api/mpc.md
      - "gs.speed": api/speed.md
      - "gs.stones": api/stones.md
      - "gs.capture": api/capture.md
      - "gs.robust": api/robust.md
      - "gs.cache": api/cache.md
      - "gs.walker": api/walker.md
      - "gs.biped": api/biped.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.docs-tree]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_signature_annotations: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            show_submodules: false
exclude_docs: |
  hooks.py
