"""Prediction over blocks of rows on a few threads: the compiled kernels and NumPy release the GIL, and blocks
are independent, so the result does not depend on the number of threads."""

from __future__ import annotations

import functools
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

from .._threads import available_threads


@functools.lru_cache(maxsize=1)
def _blas_controller():
    """threadpoolctl's view of the loaded BLAS, found once: finding it walks every loaded library (about 3 ms
    with torch loaded), far more than a small prediction takes. NumPy's BLAS, the one prediction calls, is
    loaded before any prediction runs."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def run_in_blocks(run: Callable[[slice], None], n: int, block_rows: int, threads: int | None = None) -> None:
    """Call ``run(rows)`` for every block of ``block_rows`` rows of ``n``, on ``threads`` threads (default:
    :func:`available_threads`)."""
    blocks = [slice(start, min(start + block_rows, n)) for start in range(0, n, block_rows)]
    threads = min(available_threads() if threads is None else int(threads), len(blocks))
    if threads <= 1:
        for rows in blocks:
            run(rows)
        return
    # The blocks are the parallelism: a multi-threaded BLAS call inside each thread would oversubscribe.
    with _blas_controller().limit(limits=1, user_api="blas"), ThreadPoolExecutor(threads) as pool:
        for _ in pool.map(run, blocks):
            pass
