"""Pure core of the CSV logger: what ends up in the run folder, tested without ROS.

No rclpy and no message packages here (test_pure_core checks it): the logger node
(:mod:`crane_control.logger_node`) decodes each raw message with the contract's codec
(:mod:`crane_msgs_py.controller_state`, :func:`crane_msgs_py.cdr.joint_state_stamp`), hands
the plain values to :class:`~crane_control.csvlog.runlog.RunLog`, and calls its ``flush``
from a timer. Reading the raw bytes instead of rclpy's message objects is what keeps the
logger cheap at 1 kHz (figures in ``docs/logger.md``).

Modules, one concern each:

- :mod:`~crane_control.csvlog.columns`: the CSV columns of a label set, and row text;
- :mod:`~crane_control.csvlog.seqtrack`: lost records, from the controller's ``seq``;
- :mod:`~crane_control.csvlog.pairing`: plant samples paired with the records answering them;
- :mod:`~crane_control.csvlog.files`: the run folder, whole-line and atomic writes;
- :mod:`~crane_control.csvlog.paramlog`: ``params.yaml`` and ``events.csv``;
- :mod:`~crane_control.csvlog.runlog`: the run log that ties them together, and the summary.
- :mod:`~crane_control.csvlog.settings`: the node's parameters (its schema).

Run folder (``output_dir``, created by :class:`~crane_control.csvlog.runlog.RunLog`, never
reused):

- ``log.csv``: one row per control step (columns:
  :class:`~crane_control.csvlog.columns.Layout`). When the labels of the controller's record
  change mid-run (another law with other entries), the rows that follow go to a new part file
  ``log.part2.csv`` (then ``log.part3.csv``, ...), each with its own header; ``time_s`` keeps
  counting from the run's first record, so the parts concatenate.
- ``events.csv``: every parameter change seen on ``/parameter_events``.
- ``params.yaml``: the parameter snapshot (ROS params-file form,
  :func:`~crane_control.csvlog.paramlog.params_yaml`).
- ``summary.json``: written at the end (:meth:`~crane_control.csvlog.runlog.RunLog.close`).
"""
