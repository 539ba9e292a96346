"""The pure core every part of the farm shares: genomes and their templates, the CTRNN and the
other controllers, mutation, experiments and presets, fitness functions, behaviour descriptors,
the wire format and key space, plug-in loading. Plain Python and numpy, deterministic under a
seeded `numpy.random.Generator`; it imports neither zenoh nor pybullet (tests/test_purity.py)."""
