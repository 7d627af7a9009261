"""How many CPU threads this process computes with: torch's intra-op pool and the BLAS/OpenMP
pools of numpy and scipy, set together.

The networks are small (64-unit layers, batches of 1 to 2048), so one thread each is fastest, and
the numpy fast paths (the rollout policy, the minibatch step, the attacks' PGD) call OpenBLAS,
which by default starts one thread per core. On a busy machine those threads wait for each other
(a 2048x64 by 64x64 product: 2 ms with two threads beside other jobs, 0.3 ms with one; a memory-
aware PA-AD run: 3x the wall time), and OpenBLAS's threaded kernels round differently from its
single-threaded ones, so a seeded run's numbers would depend on the machine's core count.
:func:`set_threads` is the one place that sets both pools; trainers, the attack and evaluation
command lines and the sweep workers call it.
"""

from __future__ import annotations

__all__ = ["set_threads"]


def set_threads(n: int) -> None:
    """Use ``n`` threads for torch and for every BLAS/OpenMP pool loaded in this process.

    Process-wide and lasting (``torch.set_num_threads`` and ``threadpoolctl.threadpool_limits``).

    Parameters
    ----------
    n : int
        Threads per pool, >= 1.

    Raises
    ------
    ValueError
        If ``n`` is not a positive integer.
    """
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"threads must be a positive integer, got {n!r}")
    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(int(n))
    threadpool_limits(limits=int(n))
