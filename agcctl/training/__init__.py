"""Best-hindsight training of the lookup controller's f_SoC table (paper §III).

- :mod:`agcctl.training.search`: compiled window cost and K_e search;
- :mod:`agcctl.training.initial`: window starts and initial states;
- :mod:`agcctl.training.fit`: mean K_e per SoC bin and the thin-bin rule;
- :mod:`agcctl.training.train`: the whole training of one configuration;
- :mod:`agcctl.training.tuning`: exhaustive search of w_e.
"""
