"""Propagators: one interface (base.Propagator), many implementations."""

import os

if os.environ.get("MIS_COMPILE_NOTICE"):  # set by `mis run`: say so when numba compiles (compile_notice.py)
    from mis.stdlib.propagators.compile_notice import announce

    announce()
