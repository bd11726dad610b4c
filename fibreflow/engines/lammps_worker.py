"""Runs one LAMMPS deck through the lammps Python module, in the current directory.

Started as a subprocess (``python -m fibreflow.engines.lammps_worker in.lammps``), alone or
under mpiexec, so that a LAMMPS error or abort can never take the caller down with it.
Exit code 0 on success; on a LAMMPS error the message goes to stderr and the code is 3.
"""
from __future__ import annotations

import sys


def main(argv: list[str]) -> int:
    deck = argv[0]
    log = argv[1] if len(argv) > 1 else "log.lammps"
    from fibreflow.engines.lammps_lib import new_lammps

    lmp = new_lammps(["-log", log, "-screen", "none", "-nocite"])
    try:
        lmp.file(deck)
    except Exception as e:  # the lammps module raises a plain Exception carrying LAMMPS's message
        print(f"LAMMPS error: {e}", file=sys.stderr, flush=True)
        return 3
    finally:
        lmp.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
