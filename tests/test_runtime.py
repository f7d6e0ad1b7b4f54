"""Process set-up of the entry points: glibc keeps freed memory for reuse."""

import platform
import resource

import numpy as np
import pytest

from compare.output import provenance
from dcone.runtime import freed_memory_kept, keep_freed_memory

glibc = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's mallopt")


@glibc
def test_a_freed_large_array_is_reused_without_page_faults():
    # conftest applied it, as the dcone command does; a second call changes nothing
    from numpy._core.multiarray import _set_madvise_hugepage

    assert keep_freed_memory() is True and freed_memory_kept() is True
    # 4 KB pages, as numba's arrays get (numpy asks for huge pages from 4 MB up)
    huge = _set_madvise_hugepage(False)
    try:
        a = np.ones(2**23)  # 64 MB: above glibc's largest mmap threshold (32 MB)
        del a
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        b = np.ones(2**23)
        faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
    finally:
        _set_madvise_hugepage(huge)
    assert b.sum() == 2**23
    # unmapped on free and mapped anew: 16385 faults, one per page (measured)
    assert faults < 100


@glibc
def test_provenance_records_it():
    assert provenance()["malloc_keeps_freed_memory"] is True
