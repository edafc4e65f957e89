"""LZF decompression of binary_compressed PCD data (:mod:`normalgrasp.untrusted`)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def lzf_decompress(data, out):
    """Unpack the LZF bytes ``data (m,) uint8`` (liblzf's format, as binary_compressed PCD files hold
    it) into ``out (n,) uint8``. Returns the bytes written, or -1 when ``data`` is corrupt or would
    overrun ``out``: every read and write is bounds-checked, as the data is untrusted."""
    m, n = data.shape[0], out.shape[0]
    i = o = 0
    while i < m:
        ctrl = np.int64(data[i])
        i += 1
        if ctrl < 32:  # a run of ctrl + 1 literal bytes
            length = ctrl + 1
            if i + length > m or o + length > n:
                return -1
            out[o:o + length] = data[i:i + length]
            i += length
            o += length
        else:  # a back-reference: length and distance packed in ctrl and the next one or two bytes
            length = ctrl >> 5
            if length == 7:
                if i >= m:
                    return -1
                length += np.int64(data[i])
                i += 1
            if i >= m:
                return -1
            ref = o - ((ctrl & 0x1F) << 8) - np.int64(data[i]) - 1
            i += 1
            length += 2
            if ref < 0 or o + length > n:
                return -1
            for t in range(length):  # byte by byte: the source may overlap what is being written
                out[o + t] = out[ref + t]
            o += length
    return o
