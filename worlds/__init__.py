"""Worlds: ROS map_server maps, their start poses and scenarios, shared by the simulator and the evaluation.

``maps`` loads a map (a shipped world by name, or any map_server yaml) into a ``World``; ``scenario``
reads the TOML files of moved obstacles, faults and drift. The shipped maps live in ``data/``.
Nothing here knows of the bus or of physics.
"""
