"""``python -m fibreflow``: the same as the ``fibreflow`` command."""
import sys

from .cli import main

sys.exit(main())
