"""Monte Carlo: many simulated samples of one scenario, and their statistics.

Owns the executor (`executor`: local processes or Dask, the DuckDB store, resume), one sample
as a pure function of (scenario, seed, index) (`sample`) and the `montecarlo` block of
summary.json (`statistics`). A sample is a simulate-mode run of `mis.interpreter.run`.
"""
