site_name: nnfdi
site_description: Fault detection and isolation with neural models of behaviour; the DAMADICS actuator.
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Reproducing the paper: reproduction.md
  - The DAMADICS simulator: simulator.md
  - Models of behaviour: models.md
  - Fault detection and isolation: fdi.md
  - Isolation at every fault size: strength.md
  - Reliability of monitoring: reliability.md
  - Plant data: plant-data.md
  - Models of a plant without faulty data: plant-data-models.md
  - The real Lublin faults: real-data.md
  - Alarms and events: alarms.md
  - The monitoring service: service.md
  - Campaigns beyond one machine: campaigns.md
  - Architecture: architecture.md
  - Development: development.md
  - API reference:
      - The main chain: api/chain.md
      - Plant (nnfdi.damadics): api/damadics.md
      - Models (nnfdi.nn): api/nn.md
      - Decision (nnfdi.fdi): api/fdi.md
      - Evaluation (nnfdi.evaluation): api/evaluation.md
      - Service (nnfdi.service): api/service.md
      - Campaigns (nnfdi.campaign): api/campaign.md
      - Plant records (nnfdi.plant_records): api/plant_records.md
      - Defaults and schema: api/defaults.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
