site_name: distnav
site_description: Distributed deep RL for indoor visual navigation — one A3C per region, a shared encoder, a region selector.
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

nav:
  - Home: index.md
  - Tasks and your own mesh: tasks.md
  - The environment: environment.md
  - Training and profiles: training.md
  - Several machines: distributed.md
  - The run folder: run-folder.md
  - Navigation and any goal: navigation.md
  - On a robot: robot.md
  - Experiments and reports: experiments.md
  - Development: development.md
  - Design notes: design-notes.md
  - API:
      - NavEnv: api/env.md
      - Navigator: api/navigator.md
      - distnav_runtime: api/runtime.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [".", "runtime"]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
