# Nightly regression of the full performance table (docs/regression.md).
# Recomputes paper Table I on the default data (30 training + 15 test days, every window
# start, w_e tuned per size) and compares it with data/baseline/table-full.json, then the
# same on the 2016 era (pre-2017 law, 2016 surrogate) against table-full-2016.json, then
# the table with the MPC reference over the whole test split and its error bar (kept as
# an artifact; the shipped baseline has no MPC column yet, docs/regression.md).
name: nightly-regression

on:
  schedule:
    - cron: "17 2 * * *"   # every night at 02:17 UTC
  workflow_dispatch: {}

jobs:
  regress-full:
    runs-on: ubuntu-latest
    timeout-minutes: 330
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Install
        run: python3 -m venv .venv && .venv/bin/pip install --quiet -c constraints.txt -e '.[dev]'
      - name: Full table regression
        run: .venv/bin/agcctl regress --profile full --no-progress --out out/regress-full.json
      - name: Full table regression, era 2016
        if: always()
        run: >-
          .venv/bin/agcctl regress --profile full --era 2016 --no-progress
          --out out/regress-full-2016.json
      - name: The MPC reference over the 15 test days, with its error bar
        if: always()
        run: >-
          .venv/bin/agcctl table --profile full --with-mpc --mpc-days 15 --no-cache
          --no-progress --out out/table-full-mpc
      - name: Keep the recomputed tables
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: regress-full
          path: |
            out/regress-full*.json
            out/table-full-mpc/
          if-no-files-found: ignore
