"""evofarm: a distributed evolution farm for legged-robot walking controllers.

The import package maps the repository's top-level folders: ``evofarm.common`` (genome,
controllers, mutation, fitness, experiments), ``evofarm.robots``, ``evofarm.worker`` and
``evofarm.server``. ``evofarm.cli`` is the command line.
"""

__version__ = "0.1.0"
