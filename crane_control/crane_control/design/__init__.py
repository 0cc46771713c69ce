"""Design tools: robustness maps and robust gain tuning for every law of the registry (pure).

- :mod:`~crane_control.design.kernel`: the metrics of many closed-loop runs at once, compiled
  from each law's own ``start``/``step`` (numba, like :mod:`crane_control.compiled`);
- :mod:`~crane_control.design.runs`: one batch of runs as plain data (plants, payload
  forces), evaluated in-process or on a worker;
- :mod:`~crane_control.design.grid`: plant grids (``NAME=start:stop:count``) and Monte Carlo
  plant sets;
- :mod:`~crane_control.design.robustness`: ``scripts/robustness`` (CSV, heatmaps, summary);
- :mod:`~crane_control.design.space`, :mod:`~crane_control.design.cost`,
  :mod:`~crane_control.design.tuning`: ``scripts/tune`` (search space from the law's gain
  schema, the robust cost, CMA-ES);
- :mod:`~crane_control.design.dask_runner`: the same evaluations in-process or on a Dask
  distributed cluster.

No rclpy here (the ROS check of tuned gains is in :mod:`crane_control.tools.tune`).
"""
