"""How the suite's processes run, apart from what they exchange (the contract is the package
above): the executor loop and signals (``executor``), publishing from a thread of its own
(``background_publisher``), the parameter schema and its ROS
declaration (``schema``, ``params``, ``paramnames``), real-time scheduling (``realtime``),
children that die with their parent (``childproc``) and one ROS domain per run (``domain``).

Importing this package is ROS-free; ``executor`` and ``params`` import rclpy.
"""
