"""The ROS 2 bridge (``guide-agent ros2``): a ROS 2 robot (Nav2, people tracker, TTS, RViz) is the
agent's world instead of the simulator. ``tracking`` is pure logic, no ROS; ``convert``,
``markers``, ``bridge`` need the ``[ros2]`` extra, imported by ``command`` only when it runs.
"""
