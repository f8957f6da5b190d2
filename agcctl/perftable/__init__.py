"""The performance table of paper Table I: training, tuning and evaluation of every size.

- :mod:`agcctl.perftable.paper`: the paper's own numbers (docs/regression.md,
  'The paper's Table I');
- :mod:`agcctl.perftable.profiles`: the full and quick runs (their data: :mod:`agcctl.data.ace`);
- :mod:`agcctl.perftable.run`: tune, train (cached) and evaluate each size;
- :mod:`agcctl.perftable.report`: the table as text, CSV, Markdown and JSON;
- :mod:`agcctl.perftable.figures`: f_SoC curves, a day's trace and the Pareto plots;
- :mod:`agcctl.perftable.regress`: comparison with a committed baseline.
"""
