"""The dds adapter keeps large sample buffers on glibc's heap (no page faults per image)."""
import platform
import resource

import pytest

from eyehand_common.transport import _cyclone


@pytest.mark.parametrize('environ', [{'EYEHAND_DDS_TUNE_MALLOC': '0'}, {'MALLOC_MMAP_THRESHOLD_': '65536'},
                                     {'GLIBC_TUNABLES': 'glibc.malloc.trim_threshold=1'}])
def test_user_choices_leave_malloc_alone(environ):
    assert _cyclone.tune_allocator(environ) is False


@pytest.mark.skipif(platform.libc_ver()[0] != 'glibc', reason='glibc only')
def test_image_buffers_taken_in_batches_are_reused_without_page_faults():
    # a take returns several samples; once they are freed together glibc would trim or unmap them
    assert _cyclone.tune_allocator({}) is True
    size = 320 * 240 * 3

    def batch():
        samples = [bytearray(size) for _ in range(4)]
        for sample in samples:
            sample[::4096] = b'\x01' * len(sample[::4096])  # touch every page

    batch()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(20):
        batch()
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
    # untuned glibc faults on almost every page here (about 3,900 of 4,500)
    assert faults < 20 * 4 * size // 4096 // 10, faults
