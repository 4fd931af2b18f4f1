# The reference documentation: mkdocs build --strict (CI) or mkdocs serve (a local preview).
site_name: lim
site_description: Input data selection and identification of Linear Incremental Models of ships for MPC, after A. Miller
docs_dir: docs
site_dir: site
theme:
  name: readthedocs
strict: true
# Under strict every warning fails the build: a page left out of the nav, a link to a page or
# an anchor that does not exist (MkDocs 1.6 only reports some of these as info by default).
validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
markdown_extensions:
  - toc:
      permalink: true
nav:
  - Home: index.md
  - The method, made precise: method.md
  - The plants: plants.md
  - Commands (lim-core): cli.md
  - The workbench (lim-tui): workbench.md
  - Table 1: table1.md
  - Design from dynamics: design.md
  - Identification: identification.md
  - The actuator: actuator.md
  - Does selection help?: selection.md
  - The real-ship path: real-ship.md
  - The MPC in closed loop: mpc.md
  - The campaign report: report.md
  - Storage and file formats: storage.md
  - Performance: performance.md
  - Departures from the spec: departures.md
  - Code layout: layout.md
