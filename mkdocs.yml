site_name: jaxmca
site_description: Deep-reinforcement-learning motion cueing for serial-robot motion simulators
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
nav:
  - Home: index.md
  - Platform model and robot: platform.md
  - Reference data: reference-data.md
  - Training and the recipe: training.md
  - Reward-weight sweep: sweep.md
  - Perception score: perception.md
  - Baselines and validation: baselines.md
  - Server and deployment: deployment.md
  - Benchmarks: benchmarks.md
  - Model card: model-card.md
  - Code layout: layout.md
  - API reference: api.md
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
markdown_extensions:
  - tables
  - admonition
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
            show_source: false
            docstring_style: null
            members_order: source
            show_root_heading: true
