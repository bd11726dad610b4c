"""Which code made a result: the git commit of the fibreflow that is running. From a checkout (an
editable install, or the source tree) git itself is asked, so a result names the very commit even
when the installed version string is older, with "+dirty" when tracked files differ from it; from a
wheel, the commit the wheel was built from (setuptools-scm writes it into the version, "+g<hash>").
"unknown" when neither is there."""
from __future__ import annotations

import functools
import re
import subprocess
from pathlib import Path


@functools.lru_cache(maxsize=1)
def commit() -> str:
    here = Path(__file__).resolve().parent
    try:
        top = subprocess.run(["git", "-C", str(here), "rev-parse", "--show-toplevel"], capture_output=True,
                             text=True, timeout=10)
        if top.returncode == 0 and (Path(top.stdout.strip()) / "fibreflow" / "provenance.py").resolve() == \
                Path(__file__).resolve():  # this file is the checkout's own, not a wheel inside some repository
            head = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                                  timeout=10).stdout.strip()
            dirty = subprocess.run(["git", "-C", str(here), "diff", "--quiet", "HEAD", "--", "."],
                                   capture_output=True, timeout=30).returncode != 0
            if head:
                return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    from . import __version__

    m = re.search(r"\+g([0-9a-f]{7,40})", __version__)
    return m.group(1) if m else "unknown"
