"""The five cogmap processes: simulator, perception, belief, planner, motion (``python -m services.NAME``)."""
