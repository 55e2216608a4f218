site_name: formation-gcs
site_description: MAVLink ground control for fixed-wing UAV formations through obstacles under unknown disturbance
docs_dir: docs
# `mkdocs build --strict` (run by .ci/run) writes here unless told otherwise; never committed.
site_dir: site

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details

# A nav entry whose page is not in docs/, a page left out of the nav, a link
# inside a page to a missing page and a missing anchor fail `mkdocs build --strict`.
validation:
  nav:
    omitted_files: warn
  links:
    anchors: warn

nav:
  - Home: index.md
  - User guide:
      - Install and first flight: install.md
      - Missions: missions.md
      - Flying real vehicles: real-vehicles.md
      - The set-point contract: setpoint-contract.md
      - Link faults and signing: link-faults.md
      - Campaigns: campaigns.md
      - The operator view: ui.md
      - Reading the report: report.md
  - Theory:
      - The scheme and its corrections: scheme.md
      - The IDO's guarantee: ido.md
      - The robust barrier filter: robust-filter.md
      - Guaranteed and measured: guarantees.md
      - Protections and their tests: protections.md
      - The JSBSim plant: jsbsim.md
  - Reference:
      - Mission file: reference/mission.md
      - Command line: reference/cli.md
      - metrics.json: reference/metrics.md
  - Performance:
      - Targets and measurements: performance.md
      - The robust filter's speed: performance-robust.md
  - Reliability: reliability.md
  - Development: development.md
