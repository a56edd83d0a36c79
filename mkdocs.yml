site_name: perch_gym
site_description: A Gymnasium + MuJoCo suite in which a quadrotor perches on planes of any incline by the ceiling effect
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - toc.follow

exclude_docs: |
  _griffe/
  _snippets/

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
  # The shipped policies' cards are included from train/policies/, and figures that several
  # pages state from docs/_snippets/ (a missing file fails the build).
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # perch_gym.baselines, .train and .envs_assets live in top-level folders that
            # setuptools installs inside perch_gym (pyproject's package-dir); this extension
            # hangs them under perch_gym so that griffe documents them by their import names;
            # the second shows the docstrings' Sphinx roles as inline code.
            extensions:
              - docs/_griffe/package_dir.py:PackageDirExtension
              - docs/_griffe/package_dir.py:SphinxRolesExtension
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: true
            # Signatures on their own lines, formatted by Ruff (the docs extra) to this width.
            separate_signature: true
            line_length: 80

nav:
  - Home: index.md
  - Environments: environments.md
  - Physics: physics.md
  - Calibration:
      - calibration/index.md
      - Fit report: calibration/calibration.md
  - Guard-gap design study:
      - design/index.md
      - Table: design/design.md
  - The scripted pipeline: scripted.md
  - Reproducing the paper: reproduce/index.md
  - Training:
      - training/index.md
      - Shipped policy cards: training/cards.md
      - Safe loading and checkpoints: safety.md
      - Experiment records:
          - experiments/index.md
          - 2026-12-14 PPO and SAC from scratch: experiments/2026-12-14-from-scratch.md
          - 2026-12-14 Performance, idle machine: experiments/2026-12-14-performance.md
          - 2026-12-15 Curricula and warm starts: experiments/2026-12-15-curricula.md
          - 2026-12-15 Imitation variants: experiments/2026-12-15-imitation.md
          - 2026-12-15 PPO fine-tuning: experiments/2026-12-15-fine-tuning.md
          - 2026-12-15 Performance, slowed machine: experiments/2026-12-15-performance.md
          - 2026-12-16 Batched benchmark episodes checked: experiments/2026-12-16-batched-benchmark.md
          - 2026-12-16 Performance checks: experiments/2026-12-16-performance-checks.md
          - 2026-12-16 Gust with turbulence: experiments/2026-12-16-gust-turbulence.md
          - 2026-12-16 Reverse curriculum from scratch: experiments/2026-12-16-reverse-curriculum.md
          - 2026-12-16 The ground, finer stages and noise: experiments/2026-12-16-ground-reverse-curriculum.md
          - 2026-12-17 The ground with an entropy bonus, TQC: experiments/2026-12-17-ground-entropy-and-tqc.md
          - 2026-12-17 Hold labels and a generalist: experiments/2026-12-17-hold-labels-and-generalist.md
          - 2026-12-18 The pipeline past the vertical: experiments/2026-12-18-pipeline-past-the-vertical.md
          - 2026-12-18 Why the generalist crashes: experiments/2026-12-18-generalist-memory.md
          - 2026-12-18 The fan's jet and PX4's loops: experiments/2026-12-18-fan-jet-gust.md
          - 2026-12-18 The generalist fine-tuned, and an LSTM: experiments/2026-12-18-generalist-fine-tuning-and-lstm.md
          - 2026-12-22 Threads, PPO's time and CrossQ: experiments/2026-12-22-training-speed-and-off-policy.md
          - 2026-12-22 An LSTM generalist, the flip taught high, a residual: experiments/2026-12-22-memory-ground-residual.md
          - 2026-12-22 SAC with a low entropy target: experiments/2026-12-22-low-entropy-sac.md
          - 2026-12-24 A smaller residual, the hold's floor, the flip at 2 m: experiments/2026-12-24-residual-scale-and-ground-2m.md
          - 2026-12-25 The residual and the history network shipped: experiments/2026-12-25-shipped-residual-and-history.md
          - 2026-12-15 to 2026-12-25 Set-up and benchmark timings: experiments/2026-12-22-setup-timings.md
  - Minari dataset: dataset.md
  - Benchmark: benchmark/index.md
  - Performance: performance.md
  - The MINCO planner: plan/index.md
  - API reference:
      - api/index.md
      - Environments: api/envs.md
      - Batched envs: api/vector.md
      - Policies: api/policies.md
      - Benchmark: api/benchmark.md
      - Parameters: api/params.md
      - Wind: api/wind.md
  - Glossary: glossary.md
  - Changelog: changelog.md
