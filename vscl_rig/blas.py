"""The one owner of the BLAS/OpenMP thread limit of vscl_rig's processes.

The rig's matrices are small and its processes share the machine's cores: measured here, an 8x8
``scipy.linalg.expm`` takes 2 ms with OpenBLAS worker threads (which also spin on the cores the other
nodes need) and 12 us without. A sweep's Dask workers are its parallelism, so each has one thread too
(as Dask's nanny sets it). The limit only takes effect in a process that sets it before numpy is first
imported, or in a child started with the environment it returns. This module imports nothing heavy.
"""

from __future__ import annotations

from collections.abc import MutableMapping
from typing import TypeVar

BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

_Env = TypeVar("_Env", bound=MutableMapping[str, str])  # the environment's own mapping type


def limit_blas_threads(env: _Env, force: bool = False) -> _Env:
    """One BLAS/OpenMP thread in ``env`` (this process's ``os.environ`` or a child's environment).

    Parameters
    ----------
    env : the environment to change (in place)
    force : also override values the environment already has (default: keep them)

    Returns
    -------
    ``env`` itself, of the type it was given (a ``dict`` stays a ``dict``)
    """
    for var in BLAS_THREAD_VARIABLES:
        if force:
            env[var] = "1"
        else:
            env.setdefault(var, "1")
    return env
