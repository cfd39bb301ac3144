"""The ROS 2 bridge (``guide-agent ros2``): a robot that runs ROS 2 (Nav2, a people tracker, a
text-to-speech node, RViz) is the agent's world instead of the simulator.

``tracking`` is pure logic (Nav2 goals, the visitor's track) and imports no ROS; ``convert``,
``markers`` and ``bridge`` need the optional ``[ros2]`` extra; ``command`` imports them only
when the command runs, so the base install stays free of ROS.
"""
