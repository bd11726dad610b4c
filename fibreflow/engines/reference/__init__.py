"""The reference engine: the paper's own method (Sections 2.1, 2.3, 2.4, Appendix A) on true
spherocylinders, compiled with numba. ``model`` holds the parameters, ``kernels`` the compiled
force and integration loops, ``state`` the arrays and their checkpoints, ``dump`` the output,
``pour`` and ``single`` drive the scenes."""
from ..._numba import configure

configure()  # numba's cache and threads, before the kernels import numba
