"""Jobs run BLAS on one thread (pycma's results depend on the BLAS thread count)."""

import threadpoolctl

from hebbx.runner import pin_blas


def _blas_threads():
    return {
        info["num_threads"]
        for info in threadpoolctl.threadpool_info()
        if info["user_api"] == "blas"
    }


def test_pin_blas_sets_and_restores_the_thread_count():
    before = _blas_threads()
    restore = pin_blas(1)
    try:
        assert _blas_threads() == {1}
    finally:
        restore()
    assert _blas_threads() == before
