"""Wilson's RVL ("Fast Lossless Depth Image Compression", 2017), compressed_depth_image_transport's `rvl`
codec: 32-bit little-endian words whose nibbles are read most significant first; a value is 3 bits per nibble,
low bits first, for as long as the nibble's top bit is set; the image is runs of (zeros, nonzeros, then each
nonzero as the zigzag of its difference from the previous nonzero). Decoding is vectorised: the runs' chain
through the values is followed by pointer doubling."""

from __future__ import annotations

import numpy as np


class RvlError(ValueError):
    """An RVL stream that does not hold the image asked of it."""


def decode_rvl(payload: np.ndarray, num_pixels: int) -> np.ndarray:
    """An RVL stream (bytes as uint8) -> its `num_pixels` uint16 values; RvlError on a stream that does not
    hold them."""
    values = _values(np.asarray(payload, np.uint8))
    starts_at, zeros, nonzeros = _runs(values, num_pixels)
    # the nonzero pixels' values: every value but the runs' (zeros, nonzeros) pairs, up to the last run's end
    is_delta = np.zeros(len(values), bool)
    is_delta[: starts_at[-1] + 2 + nonzeros[-1]] = True
    is_delta[starts_at] = is_delta[starts_at + 1] = False
    positive = values[is_delta]
    delta = (positive >> 1) ^ -(positive & 1)
    # ... and where they go: each run's nonzero pixels, after its zeros
    first_pixel = np.cumsum(zeros + nonzeros) - nonzeros
    edges = (np.bincount(first_pixel, minlength=num_pixels + 1)
             - np.bincount(first_pixel + nonzeros, minlength=num_pixels + 1))
    out = np.zeros(num_pixels, np.uint16)
    out[np.cumsum(edges[:num_pixels]) > 0] = np.cumsum(delta) & 0xFFFF
    return out


def _values(data: np.ndarray) -> np.ndarray:
    """The stream's variable-length values (int64): the nibbles of each 32-bit little-endian word most
    significant first, 3 bits each, low bits first, a value's last nibble the one without its top bit."""
    by_word = data[: data.size // 4 * 4].reshape(-1, 4)[:, ::-1]  # a word's bytes, most significant first
    nibbles = np.empty(by_word.size * 2, np.uint8)
    nibbles[0::2], nibbles[1::2] = (by_word >> 4).ravel(), by_word.ravel() & 15
    ends = np.flatnonzero(nibbles < 8)  # each value's last nibble
    if ends.size == 0:
        raise RvlError("no values")
    starts = np.concatenate([[0], ends[:-1] + 1])
    length, digits = ends - starts + 1, nibbles & 7
    values = digits[starts].astype(np.int64)
    for place in range(1, int(length.max())):  # the values' second nibbles, their third, ...
        longer = np.flatnonzero(length > place)
        values[longer] |= digits[starts[longer] + place].astype(np.int64) << (3 * place)
    return values


def _runs(values: np.ndarray, num_pixels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each run's (zeros, nonzeros) pair stands among the values, and the pair, for the runs that
    cover the image. A run starts where the previous one's values end (i -> i + 2 + nonzeros): that chain
    from value 0 is followed by pointer doubling, every position's jump at once, so the steps are
    log2(runs), not one per run."""
    n = len(values)
    if n < 2:
        raise RvlError("the data ends before the image")
    jump = np.full(n + 1, n, np.int64)  # n: past the data
    jump[: n - 1] = np.minimum(np.arange(n - 1) + 2 + values[1:], n)
    chain, step = np.zeros(1, np.int64), jump
    while True:  # chain: the starts within 2^k jumps of 0; step: 2^k jumps
        further = step[chain]
        further = further[further < n]
        grown = np.union1d(chain, further)
        if grown.size == chain.size:
            break
        chain, step = grown, step[step]
    chain = chain[chain < n - 1]
    zeros, nonzeros = values[chain], values[chain + 1]
    covered = np.cumsum(zeros + nonzeros)
    last = int(np.searchsorted(covered, num_pixels))  # the run that reaches the image's end
    beyond = np.flatnonzero((covered > num_pixels) | (chain + 2 + nonzeros > n))
    if beyond.size and beyond[0] <= last:  # as a run by run reading meets them: the first fault
        raise RvlError("runs beyond the image or the data")
    if last >= len(chain):
        raise RvlError("the data ends before the image")
    return chain[: last + 1], zeros[: last + 1], nonzeros[: last + 1]


def encode_rvl(values: np.ndarray) -> bytes:
    """Wilson's RVL of uint16 values, as compressed_depth_image_transport's encoder writes it (a loop per
    value: for tests and benchmarks, not for the pipeline)."""
    words, word, nibbles = [], 0, 0

    def vle(value: int) -> None:
        nonlocal word, nibbles
        while True:
            nibble, value = value & 7, value >> 3
            word = ((word << 4) | nibble | (8 if value else 0)) & 0xFFFFFFFF
            nibbles += 1
            if nibbles == 8:
                words.append(word)
                word, nibbles = 0, 0
            if not value:
                return

    flat, i, previous = [int(v) for v in np.ravel(values)], 0, 0
    while i < len(flat):
        zeros = 0
        while i + zeros < len(flat) and flat[i + zeros] == 0:
            zeros += 1
        vle(zeros)
        i += zeros
        nonzeros = 0
        while i + nonzeros < len(flat) and flat[i + nonzeros] != 0:
            nonzeros += 1
        vle(nonzeros)
        for current in flat[i:i + nonzeros]:
            delta = current - previous
            vle(((delta << 1) ^ (delta >> 31)) & 0xFFFFFFFF)
            previous = current
        i += nonzeros
    if nibbles:
        words.append((word << 4 * (8 - nibbles)) & 0xFFFFFFFF)
    return np.array(words, "<u4").tobytes()
