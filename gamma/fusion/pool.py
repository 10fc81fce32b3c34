"""Flat arrays holding one variable-size block of rows per map: the storage of the fusion maps.

Every map owns a block of rows ``base[k] .. base[k] + cap[k] - 1`` in each array of the pool,
so one map's capacity follows its own content rather than the fullest map's. Blocks are
bump-allocated at ``top``: a block that grows is extended in place when it is the last one,
else moved to the top, leaving its old rows dead. When a growing block does not fit, the pool
is compacted: the rows in use are copied into new arrays, the growing block last, with as
many spare rows as the other blocks hold (a lone block then grows like a doubling array; many
blocks share spare room in proportion to their number, so compactions stay rare). When
blocks shrink (``shrink``, at a map's reset) and the pool holds more than 1.5 times the
blocks' rows, it is compacted with a quarter of spare rows. Hence at all times

    rows allocated <= 2 * sum(cap) (<= 1.5 * sum(cap) after a shrink, or the initial size),

and growth stays amortized O(1) per row.
"""

from __future__ import annotations

import numpy as np


def block_rows(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Row indices ``starts[k] .. starts[k] + lengths[k] - 1`` of every block, concatenated.

    Args:
        starts: (B,) int64 first rows.
        lengths: (B,) int64 non-negative lengths.

    Returns:
        (sum(lengths),) int64 row indices, block by block.
    """
    starts = np.asarray(starts, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    offsets = np.cumsum(lengths) - lengths
    return np.repeat(starts - offsets, lengths) + np.arange(int(lengths.sum()), dtype=np.int64)


class BlockPool:
    """Columns of rows shared by B blocks.

    Args:
        n_blocks: B.
        rows: initial rows per block.
        columns: name -> (trailing shape, dtype, fill value) of each array; fresh rows hold the
            fill value, or are left uninitialised where it is None (rows past what a block
            uses that nothing reads).

    Attributes:
        arrays: name -> (size, *trailing shape) array.
        base: (B,) int64 first row of each block.
        cap: (B,) int64 rows of each block.
    """

    def __init__(self, n_blocks: int, rows: int, columns: dict[str, tuple[tuple, type, object]]):
        self.columns = columns
        self.base = np.arange(n_blocks, dtype=np.int64) * rows
        self.cap = np.full(n_blocks, rows, dtype=np.int64)
        self.top = n_blocks * rows
        self.arrays = {name: self._new(name, self.top) for name in columns}

    def _new(self, name: str, size: int) -> np.ndarray:
        shape, dtype, fill = self.columns[name]
        if fill is None:  # zeros: calloc'd pages, no cost until written
            return np.zeros((size, *shape), dtype=dtype)
        return np.full((size, *shape), fill, dtype=dtype)

    @property
    def size(self) -> int:
        """Rows allocated in each array."""
        return len(next(iter(self.arrays.values())))

    @property
    def nbytes(self) -> int:
        """Bytes held by the arrays and the block tables."""
        return sum(a.nbytes for a in self.arrays.values()) + self.base.nbytes + self.cap.nbytes

    def _fill(self, rows: np.ndarray | slice) -> None:
        for name, a in self.arrays.items():
            fill = self.columns[name][2]
            if fill is not None:
                a[rows] = fill

    def grow(self, k: int, rows: int, keep: int, used: np.ndarray) -> None:
        """Give block k ``rows`` rows (more than it has), keeping its first ``keep`` rows; the
        others hold the fill value.

        Args:
            k: block index.
            rows: new number of rows, > cap[k].
            keep: rows of block k to keep, <= cap[k].
            used: (B,) rows of each block that hold data (what a compaction copies).
        """
        b, c = int(self.base[k]), int(self.cap[k])
        if b + c == self.top and b + rows <= self.size:  # the last block: extend in place
            self._fill(slice(b + keep, b + rows))
        elif self.top + rows <= self.size:  # move to the top
            nb = self.top
            for a in self.arrays.values():
                a[nb:nb + keep] = a[b:b + keep]
            self._fill(slice(nb + keep, nb + rows))
            self.base[k] = b = nb
        else:
            caps = self.cap.copy()
            caps[k] = rows
            used = np.minimum(np.asarray(used, dtype=np.int64), self.cap)
            used[k] = keep
            self._compact(caps, used, spare=int(caps.sum()) - rows, last=k)
            return
        self.cap[k] = rows
        self.top = max(self.top, b + rows)

    def shrink(self, ks, rows, used: np.ndarray) -> None:
        """Cut blocks ``ks`` to at most ``rows`` rows and fill them with the fill value (their
        data is dropped); compact if the pool then holds more than 1.5 times the blocks' rows.

        Args:
            ks: (K,) block indices.
            rows: rows to keep at most, one number or (K,) per block.
            used: (B,) rows of each block that hold data after this call (0 for ``ks``).
        """
        ks = np.asarray(ks, dtype=np.int64)
        self.cap[ks] = np.minimum(self.cap[ks], np.asarray(rows, dtype=np.int64))
        self.top = int((self.base + self.cap).max())
        self._fill(block_rows(self.base[ks], self.cap[ks]))
        total = int(self.cap.sum())
        if self.size > total + total // 2:
            self._compact(self.cap.copy(), np.minimum(np.asarray(used, dtype=np.int64),
                                                      self.cap), spare=total // 4)

    def _compact(self, caps: np.ndarray, used: np.ndarray, spare: int, last: int = -1) -> None:
        """New arrays holding blocks of ``caps`` rows back to back (block ``last``, if any, at
        the end, so that it can grow in place) and ``spare`` free rows; the first ``used[k]``
        rows of every block are copied."""
        total = int(caps.sum())
        order = np.arange(len(caps))
        if last >= 0:
            order = np.concatenate([order[order != last], [last]])
        base = np.empty(len(caps), dtype=np.int64)
        base[order] = np.cumsum(caps[order]) - caps[order]
        src = block_rows(self.base, used)
        dst = block_rows(base, used)
        for name, old in self.arrays.items():
            new = self._new(name, total + spare)
            new[dst] = old[src]
            self.arrays[name] = new
        self.base, self.cap, self.top = base, caps.astype(np.int64), total
