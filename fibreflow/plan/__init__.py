"""The engine-neutral plan of a run, computed once from a validated scene: the fibre's derived
quantities (``fibre``), where the fibres start and how they are released (``fill``), the pour's
rules and cadence (``pour``, ``rules``) and the single-fibre tests' measurement (``single``).
Nothing here knows an engine."""
