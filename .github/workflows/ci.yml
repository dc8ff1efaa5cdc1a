# Unit tests, then the regression suite (configs/ci) as a JUnit report and a job summary.
name: ci

on:
  push:
  pull_request:

permissions:
  contents: read
  checks: write # the JUnit report is published as a check run

jobs:
  test:
    runs-on: ubuntu-latest
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
          cache-dependency-path: pyproject.toml

      - name: Setup
        run: make setup

      - name: Unit tests
        run: make test

      # Runs even when a unit test failed, so the regression numbers are always on the page.
      - name: Regression suite (igps batch configs/ci)
        if: ${{ !cancelled() }}
        run: .venv/bin/igps batch configs/ci --out runs/batch --junit junit.xml --markdown summary.md --quiet

      - name: Job summary
        if: ${{ !cancelled() }}
        run: |
          if [ -f summary.md ]; then cat summary.md >> "$GITHUB_STEP_SUMMARY"; fi

      - name: Publish JUnit report
        if: ${{ !cancelled() }}
        uses: mikepenz/action-junit-report@v5
        with:
          report_paths: junit.xml
          check_name: igps regression suite
          include_passed: true
          detailed_summary: true

      - name: Keep the batch results
        if: ${{ !cancelled() }}
        uses: actions/upload-artifact@v4
        with:
          name: igps-batch
          path: |
            junit.xml
            summary.md
            runs/batch/batch.json
            runs/batch/results/
          if-no-files-found: ignore
