"""The browser dashboard: a page that shows the crane live and tunes it (docs/dashboard.md).

``settings`` (the node's schema), ``protocol`` (the JSON of the ``/ws`` wire, pure),
``server`` (the HTTP/WebSocket server in its own asyncio thread, no rclpy), ``node`` (the ROS
node ``crane_dashboard`` that feeds it) and ``static/`` (the page).
"""
