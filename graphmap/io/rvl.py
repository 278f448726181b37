"""Wilson's RVL ("Fast Lossless Depth Image Compression", 2017), compressed_depth_image_transport's `rvl`
codec: 32-bit little-endian words whose nibbles are read most significant first; a value is 3 bits per nibble,
low bits first, for as long as the nibble's top bit is set; the image is runs of (zeros, nonzeros, then each
nonzero as the zigzag of its difference from the previous nonzero). Decoding is vectorised but for one Python
step per run of nonzero pixels."""

from __future__ import annotations

import numpy as np


class RvlError(ValueError):
    """An RVL stream that does not hold the image asked of it."""


def decode_rvl(payload: np.ndarray, num_pixels: int) -> np.ndarray:
    """An RVL stream (bytes as uint8) -> its `num_pixels` uint16 values; RvlError on a stream that does not
    hold them."""
    data = np.asarray(payload, np.uint8)
    words = np.frombuffer(data[: data.size // 4 * 4].tobytes(), "<u4")
    nibbles = ((words[:, None] >> np.arange(28, -1, -4, dtype=np.uint32)) & 0xF).ravel().astype(np.int64)
    ends = np.flatnonzero((nibbles & 8) == 0)  # each value's last nibble
    if ends.size == 0:
        raise RvlError("no values")
    starts = np.concatenate([[0], ends[:-1] + 1])
    place = np.arange(ends[-1] + 1) - np.repeat(starts, ends - starts + 1)
    values = np.add.reduceat((nibbles[: ends[-1] + 1] & 7) << (3 * place), starts)
    out = np.zeros(num_pixels, np.uint16)
    runs_at, runs_len, deltas_at = [], [], []
    i = pixel = 0
    while pixel < num_pixels:  # one step per run of nonzero pixels
        if i + 1 >= len(values):
            raise RvlError("the data ends before the image")
        zeros, nonzeros = int(values[i]), int(values[i + 1])
        if pixel + zeros + nonzeros > num_pixels or i + 2 + nonzeros > len(values):
            raise RvlError("runs beyond the image or the data")
        runs_at.append(pixel + zeros)
        runs_len.append(nonzeros)
        deltas_at.append(i + 2)
        pixel += zeros + nonzeros
        i += 2 + nonzeros
    lengths = np.asarray(runs_len, np.int64)
    offsets = np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    positive = values[np.repeat(np.asarray(deltas_at, np.int64), lengths) + offsets]
    delta = (positive >> 1) ^ -(positive & 1)
    out[np.repeat(np.asarray(runs_at, np.int64), lengths) + offsets] = np.cumsum(delta) & 0xFFFF
    return out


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
