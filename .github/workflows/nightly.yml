# Nightly campaigns on the simulator: run the campaign set, compare with the previous
# night's metrics (red on a significant regression), keep the report and the history.
name: nightly

on:
  schedule:
    - cron: "17 2 * * *"          # every night, 02:17 UTC
  workflow_dispatch:
    inputs:
      trials:
        description: "trials per campaign"
        default: "20"

permissions:
  contents: write                  # github-action-benchmark pushes its history to gh-pages

concurrency:
  group: nightly
  cancel-in-progress: false

jobs:
  nightly:
    runs-on: ubuntu-latest
    timeout-minutes: 180
    env:
      BENCHCTL_RUNS: runs
      TRIALS: ${{ github.event.inputs.trials || '20' }}
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip

      - name: Install
        run: |
          python -m pip install --upgrade pip
          python -m pip install -e ".[test]" "dask[distributed]>=2024.1"

      - name: Restore the previous night's metrics
        uses: actions/cache/restore@v4
        with:
          path: baseline
          key: nightly-metrics-${{ github.run_id }}
          restore-keys: nightly-metrics-

      - name: Run the campaign set on the simulator
        run: benchctl nightly --trials "$TRIALS" --runs runs --report-dir nightly-report

      - name: Simulator speed benchmark
        run: |
          python benchmarks/sim_speed.py --quick | tee nightly-report/sim_speed.log
          tail -n 1 nightly-report/sim_speed.log > nightly-report/sim_speed.json
          python - <<'PY'
          import json
          from analysis.metrics import speed_metric
          s = json.load(open("nightly-report/sim_speed.json"))
          extra = [speed_metric("sim_speed/realtime_factor", s["realtime_factor"]),
                   speed_metric("sim_speed/realtime_factor_single", s["realtime_factor_single"])]
          for name in ("benchmark.json", "benchmark-bigger.json"):
              p = f"nightly-report/{name}"
              json.dump(json.load(open(p)) + extra, open(p, "w"), indent=2)
          PY

      - name: Compare with the previous night
        run: |
          if [ -f baseline/benchmark.json ]; then
            benchctl compare baseline/benchmark.json nightly-report/benchmark.json --speed-threshold 0.3
          else
            echo "no baseline yet: this night becomes the baseline"
          fi

      - name: Upload the report
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: nightly-report-${{ github.run_number }}
          path: |
            nightly-report/
            runs/*/manifest.json
            runs/*/results.json
            runs/*/trials.csv
            runs/*/figures/
          if-no-files-found: warn

      - name: Keep tonight's metrics as the next baseline
        if: success()
        run: mkdir -p baseline && cp nightly-report/benchmark*.json baseline/

      - name: Save the baseline
        if: success()
        uses: actions/cache/save@v4
        with:
          path: baseline
          key: nightly-metrics-${{ github.run_id }}

      - name: Metric history (bigger is better)
        if: success()
        uses: benchmark-action/github-action-benchmark@v1
        with:
          name: benchctl nightly (bigger is better)
          tool: customBiggerIsBetter
          output-file-path: nightly-report/benchmark-bigger.json
          github-token: ${{ secrets.GITHUB_TOKEN }}
          auto-push: true
          alert-threshold: "150%"
          comment-on-alert: false
          fail-on-alert: false       # regressions are judged by benchctl compare (confidence intervals)

      - name: Metric history (smaller is better)
        if: success()
        uses: benchmark-action/github-action-benchmark@v1
        with:
          name: benchctl nightly (smaller is better)
          tool: customSmallerIsBetter
          output-file-path: nightly-report/benchmark-smaller.json
          github-token: ${{ secrets.GITHUB_TOKEN }}
          auto-push: true
          alert-threshold: "150%"
          comment-on-alert: false
          fail-on-alert: false
