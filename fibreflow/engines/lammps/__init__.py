"""The LAMMPS engine: fibres as sphere chains (chain, model, system), the decks' contexts (decks),
the templates' caller (driver), the watched worker process (runner, worker) and loading the PyPI
build (lib). ``driver`` is the engine interface fibreflow.engines dispatches to."""
