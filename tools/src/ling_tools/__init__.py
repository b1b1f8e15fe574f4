"""LING fleet tooling: what only operators, tests and benchmarks need.

``ling_tools.cli`` is the ``ling`` command, ``ling_tools.launcher`` a whole fleet as local
processes (``ling up``, the demo, the end-to-end tests), ``ling_tools.demo`` the teaching demo;
the simulated trainers, the similarity score, the teaching simulation and the robot contract
checker serve tests and benchmarks. Nothing but tests and benchmarks imports this package
(docs/layers.md).
"""
