"""The library behind ``scripts/``: the command lines there parse their options and call
these modules, which hold the work (no script imports another).

- :mod:`~crane_control.tools.procs`: node processes with their logs, started and stopped
  the way ``ros2 launch`` does;
- :mod:`~crane_control.tools.runs`: run folders (checked, created, undone after a failed
  start), a growing log's rows, the report of a finished run;
- :mod:`~crane_control.tools.graph`: what a script sees of the ROS graph (rclpy);
- :mod:`~crane_control.tools.procstat`: CPU, wake-ups and memory of processes from /proc;
- :mod:`~crane_control.tools.compare`, :mod:`~crane_control.tools.bench`,
  :mod:`~crane_control.tools.soak`, :mod:`~crane_control.tools.failsafe`: the figures,
  tables and checks of the script of the same name.

The cases come from :mod:`crane_control.scenarios`, the laws from
:data:`crane_control.laws.LAWS`.
"""
