"""Worlds: ROS map_server maps, their start poses and scenarios, shared by the simulator and the evaluation.

``maps`` loads a map (a shipped world by name, any map_server yaml, or a folder holding one) into a
``World`` and writes one; ``scenario`` reads the TOML files of moved obstacles, faults and drift. The
shipped maps live in ``data/``. ``generate`` builds offices, houses and warehouses (with
``floorplans``, ``warehouses``, ``furniture`` and ``canvas``) as arrays. Nothing here knows of the bus
or of physics.
"""
