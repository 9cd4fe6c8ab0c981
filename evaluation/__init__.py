"""The application layer: missions run over the bus, judged from the simulator's truth.

``harness`` sends a mission and watches the run (the only reader of ``sim/truth``), ``explore`` and
``reach`` run the whole system under the supervisor, ``report`` writes metrics and pictures,
``paths`` measures shortest paths on the true map, ``chaos`` kills processes during a run.
Imports ``schemas``, ``runtime`` and ``worlds``; never a service's code.
"""
