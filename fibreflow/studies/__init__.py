"""Studies over many runs: sweep files expanded into run directories (``sweep``), run locally on a
pool of workers (``pool``), and collected into statistics over seeds (``collect``)."""
