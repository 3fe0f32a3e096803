"""The pair list's row scan, eight candidates at a time (SIMD stream compaction).

A row of the cell search is one contiguous index range [j_first, j_end) of sorted particles
(see neighbours). The pair list keeps, in index order, the candidates j of a row within the
radius of its destination i (pair_list). Done one candidate at a time, that is a dozen
instructions per candidate (three loads, the squared distance, a compare, a store and the
cursor's step), and about 55 candidates per destination on the bench scene, for about 8 kept.

:func:`scan_block` takes LANES = 8 consecutive candidates b..b+7 at once: three vector loads,
the squared distances and one vector comparison give an 8-bit mask of the lanes within the
radius (lanes at or past j_end masked off). Row ``mask`` of :data:`LANE_TABLE` lists those
lanes in increasing order, so b + that row, stored as 8 int32 at the cursor, writes the kept
indices first, in index order, as the scalar scan would, and the cursor moves on by the mask's
population count. The up to 7 slots written beyond the kept ones are overwritten by the next
block or left beyond the destination's end (the caller's capacity check allows for them).
numba's LLVM vectorises neither the scalar scan nor an unrolled eight-lane form of it (the
mask's shifts and the table's index stay scalar), so the block is written as LLVM vector IR.

The squared distance is ((dx dx + dy dy) + dz dz), each operation rounded: it may differ from
a contracted (fused) form by an ulp, which can only move a candidate lying at the radius
2h + skin itself, never one the pair loop keeps (within 2h: the radius exceeds 2h by at least
pair_list.ROUNDING h = 1e-9 h, some ten million ulps of r^2).
The lists are therefore the same as the scalar scan's up to such candidates, and the rates the
same bit for bit (tests/test_block_scan.py, tests/test_pair_list.py).

Reads: the block loads x[b..b+7] even where the row ends earlier; :func:`scan_row` takes the
last candidates one by one where that would read past the end of the arrays. The lanes past
the row's end are masked, whatever their values (unset parked slots included).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit
from numba.core import types
from numba.extending import intrinsic

#: Candidates per block: eight float64 lanes, one AVX-512 register (two AVX2 ones).
LANES = 8


def _lane_table() -> np.ndarray:
    """Row m (flattened, LANES entries each): the lanes whose bit is set in m, in increasing
    order, then zeros."""
    table = np.zeros((1 << LANES, LANES), dtype=np.int32)
    for mask in range(1 << LANES):
        kept = [lane for lane in range(LANES) if mask >> lane & 1]
        table[mask, : len(kept)] = kept
    return table.reshape(-1)


#: The lanes of each mask, in order (compiled in as a constant: 8 KiB).
LANE_TABLE = _lane_table()


@intrinsic
def scan_block(typingctx, x, y, z, b, end, x_i, y_i, z_i, radius2, sources, cursor, lane_table):
    """Write the candidates of b..min(b + LANES, end) - 1 within sqrt(radius2) of (x_i, y_i,
    z_i) to ``sources[cursor:]`` in index order; return the cursor moved past them.

    b, end and cursor are uint64; the caller guarantees b + LANES <= len(x) and LANES free
    slots from ``cursor`` on. Writes ``sources[cursor:cursor + LANES]`` whatever it keeps.
    """
    def vector_of(a, dtype):  # mutable or not (the lane table is a compiled-in constant)
        return isinstance(a, types.Array) and a.dtype == dtype and a.ndim == 1 and a.layout == "C"

    if (not all(vector_of(a, types.float64) for a in (x, y, z))
            or not all(vector_of(a, types.int32) for a in (sources, lane_table))
            or any(v != types.float64 for v in (x_i, y_i, z_i, radius2))
            or any(v != types.uint64 for v in (b, end, cursor))):
        return None  # numba then reports the arguments it could not type
    sig = types.uint64(x, y, z, b, end, x_i, y_i, z_i, radius2, sources, cursor, lane_table)

    def codegen(context, builder, signature, args):
        xs, ys, zs, b, end, x_i, y_i, z_i, radius2, sources, cursor, table = args
        arg_types = signature.args

        def data(k, value):
            return context.make_array(arg_types[k])(context, builder, value).data

        i32, i64 = ir.IntType(32), ir.IntType(64)
        f64s, i32s, i64s = (ir.VectorType(t, LANES) for t in (ir.DoubleType(), i32, i64))
        lane_zero = ir.Constant(i32s, [0] * LANES)

        def splat(value, vector_type):
            first = builder.insert_element(ir.Constant(vector_type, ir.Undefined), value, ir.Constant(i32, 0))
            return builder.shuffle_vector(first, ir.Constant(vector_type, ir.Undefined), lane_zero)

        def vector_at(pointer, index, vector_type):
            return builder.bitcast(builder.gep(pointer, [index]), vector_type.as_pointer())

        r2 = None
        for k, centre in ((0, x_i), (1, y_i), (2, z_i)):
            d = builder.fsub(splat(centre, f64s), builder.load(vector_at(data(k, (xs, ys, zs)[k]), b, f64s), align=8))
            square = builder.fmul(d, d)
            r2 = square if r2 is None else builder.fadd(r2, square)
        inside = builder.fcmp_ordered("<", r2, splat(radius2, f64s))
        lane_index = builder.add(splat(b, i64s), ir.Constant(i64s, list(range(LANES))))
        in_row = builder.icmp_unsigned("<", lane_index, splat(end, i64s))
        mask_bits = builder.bitcast(builder.and_(inside, in_row), ir.IntType(LANES))
        mask = builder.zext(mask_bits, i64)
        row = builder.load(vector_at(data(11, table), builder.mul(mask, ir.Constant(i64, LANES)), i32s), align=4)
        kept = builder.add(row, splat(builder.trunc(b, i32), i32s))
        builder.store(kept, vector_at(data(9, sources), cursor, i32s), align=4)
        return builder.add(cursor, builder.zext(builder.ctpop(mask_bits), i64))

    return sig, codegen


@njit(cache=True, inline="always")
def scan_row(j_first, j_end, x_i, y_i, z_i, x, y, z, radius2, sources, cursor):
    """Write the candidates j_first..j_end - 1 within sqrt(radius2) of (x_i, y_i, z_i) to
    ``sources[cursor:]`` in index order and return the cursor past them: by blocks of LANES
    (:func:`scan_block`), and one by one where a block would read past the arrays' end.
    Needs LANES free slots beyond the candidates' count."""
    n = np.uint64(x.shape[0])
    b = np.uint64(j_first)
    end = np.uint64(j_end)
    lanes = np.uint64(LANES)
    while b < end:
        if b + lanes <= n:
            cursor = scan_block(x, y, z, b, end, x_i, y_i, z_i, radius2, sources, cursor, LANE_TABLE)
            b += lanes
        else:
            for j in range(b, end):
                dx = x_i - x[j]
                dy = y_i - y[j]
                dz = z_i - z[j]
                sources[cursor] = j
                cursor += np.uint64(dx * dx + dy * dy + dz * dz < radius2)
            b = end
    return cursor
