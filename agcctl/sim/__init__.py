"""Running the closed loop over an ACE series.

- :mod:`agcctl.sim.compiled`: the compiled loop (numba), one specialization per RegD law;
- :mod:`agcctl.sim.simulate`: ``simulate`` and its reference (Python, any controller) and
  fast (compiled, registered laws) paths, the result type and the quantized variant the
  real-time replay equals.
"""
