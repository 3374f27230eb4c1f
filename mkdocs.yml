# The documentation site: `make docs` (regenerates the reference pages with tools/docs_pages.py, then
# `mkdocs build --strict` into out/site/); `make test` builds it strict as well (make docs-check).
# Pinned tools: requirements-docs.txt.
site_name: kmdkl_racing
site_description: KM-DKL opponent prediction and uncertainty-aware MPCC overtaking for two 1/10-scale racecars
docs_dir: docs
site_dir: out/site
strict: true
use_directory_urls: false

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.highlight

validation:
  nav:
    omitted_files: info   # a page not (yet) in the nav is built and reachable by link; the generated ones are all listed
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            show_submodules: false
            show_if_no_docstring: false
            filters: ["!^_"]
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Architecture: architecture.md
  - Running the cars:
      - Running with ROS: operations/ros.md
      - Installing on a car: operations/installing.md
      - Releases and models on a car: operations/releases.md
      - Fine-tune, gate, swap a model: model-lifecycle.md
      - Faults and diagnostics: operations/faults.md
      - Network safety: network-safety.md
  - Simulation and data:
      - The simulator: simulator.md
      - Datasets and bags: datasets.md
  - Design:
      - MPCC: design/mpcc.md
      - State estimation: design/estimation.md
      - Opponent prediction: design/prediction.md
      - Calibration: design/calibration.md
      - Opponents never seen: design/unseen.md
      - Timing and real time: design/realtime.md
  - The experiment:
      - Reproducing it: experiment/reproduce.md
      - Results: experiment/results.md
      - Earlier runs: experiment/history.md
  - Development:
      - Fuzz testing: fuzzing.md
  - Reference:
      # reference:begin (tools/docs_pages.py writes this part)
      - Nodes:
          - reference/nodes/index.md
          - ackermann_adapter: reference/nodes/ackermann_adapter.md
          - car_description: reference/nodes/car_description.md
          - estimator_node: reference/nodes/estimator_node.md
          - lap_timer: reference/nodes/lap_timer.md
          - mpcc_node: reference/nodes/mpcc_node.md
          - predictor_node: reference/nodes/predictor_node.md
          - race_monitor: reference/nodes/race_monitor.md
          - sim_node: reference/nodes/sim_node.md
          - state_exchange: reference/nodes/state_exchange.md
          - track_publisher: reference/nodes/track_publisher.md
      - Launch files: reference/launch.md
      - Configuration:
          - reference/config/index.md
          - cars/ego/estimator.yaml: reference/config/cars-ego-estimator.md
          - cars/ego/mpcc.yaml: reference/config/cars-ego-mpcc.md
          - cars/ego/nodes.yaml: reference/config/cars-ego-nodes.md
          - cars/ego/vehicle.yaml: reference/config/cars-ego-vehicle.md
          - cars/opp/estimator.yaml: reference/config/cars-opp-estimator.md
          - cars/opp/nodes.yaml: reference/config/cars-opp-nodes.md
          - cars/opp/vehicle.yaml: reference/config/cars-opp-vehicle.md
          - datasets.yaml: reference/config/datasets.md
          - diagnostic_aggregator.yaml: reference/config/diagnostic_aggregator.md
          - estimator.yaml: reference/config/estimator.md
          - experiment.yaml: reference/config/experiment.md
          - experiment_calibration.yaml: reference/config/experiment_calibration.md
          - experiment_multi.yaml: reference/config/experiment_multi.md
          - experiment_multi_band.yaml: reference/config/experiment_multi_band.md
          - experiment_multi_calibration.yaml: reference/config/experiment_multi_calibration.md
          - experiment_multi_step.yaml: reference/config/experiment_multi_step.md
          - experiment_ood.yaml: reference/config/experiment_ood.md
          - experiment_ood_close_switch.yaml: reference/config/experiment_ood_close_switch.md
          - experiment_ood_switch.yaml: reference/config/experiment_ood_switch.md
          - experiment_unseen_ablation.yaml: reference/config/experiment_unseen_ablation.md
          - experiment_unseen_band.yaml: reference/config/experiment_unseen_band.md
          - experiment_unseen_band_step.yaml: reference/config/experiment_unseen_band_step.md
          - experiment_unseen_suite.yaml: reference/config/experiment_unseen_suite.md
          - mpcc_ego.yaml: reference/config/mpcc_ego.md
          - mpcc_opponent_aggressive.yaml: reference/config/mpcc_opponent_aggressive.md
          - mpcc_opponent_cooperative.yaml: reference/config/mpcc_opponent_cooperative.md
          - mpcc_opponent_fast.yaml: reference/config/mpcc_opponent_fast.md
          - mpcc_opponent_late_blocker.yaml: reference/config/mpcc_opponent_late_blocker.md
          - mpcc_opponent_passive.yaml: reference/config/mpcc_opponent_passive.md
          - nodes.yaml: reference/config/nodes.md
          - predictor.yaml: reference/config/predictor.md
          - sensors.yaml: reference/config/sensors.md
          - sim.yaml: reference/config/sim.md
          - sim_node.yaml: reference/config/sim_node.md
          - tracks/l_shape.yaml: reference/config/tracks-l_shape.md
          - tracks/oval.yaml: reference/config/tracks-oval.md
          - vehicle.yaml: reference/config/vehicle.md
      - Command line: reference/cli.md
      - Messages: reference/messages.md
      - result.json: reference/result-json.md
      - API:
          - reference/api/index.md
          - base: reference/api/base.md
          - sim: reference/api/sim.md
          - data: reference/api/data.md
          - estimation: reference/api/estimation.md
          - prediction: reference/api/prediction.md
          - control: reference/api/control.md
          - ros: reference/api/ros.md
          - session: reference/api/session.md
          - apps: reference/api/apps.md
      # reference:end
  - Changelog: changelog.md
