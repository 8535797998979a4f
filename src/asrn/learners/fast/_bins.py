"""The bin of an update inside the compiled kernels: eight edges in one vector comparison.

The kernels keep an agent's bin edges in an array padded with ``+inf`` to
:data:`asrn.learners.fast._kernel.PADDED_EDGES` (16) entries. The bin of ``v`` is the number of
edges ``1..15`` at or below it (the rule of :func:`asrn._scheme_kernels.bin_of`): two calls of
:func:`count_at_or_below`, each one vector comparison of eight edges with ``v``, the mask's bits
counted. Written as a loop of compares, the count compiles to fifteen dependent adds, which sit on
the chain from one pull's update to the next; the vector form takes a few cycles.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

_LANES = 8


@intrinsic
def count_at_or_below(typingctx, edges, start, v, mask):
    """How many of ``edges[start : start + 8]`` are ``<= v``, among the lanes set in ``mask``.

    ``edges`` is a contiguous float64 array with at least ``start + 8`` entries (not checked);
    ``mask`` selects lanes (bit ``j``: ``edges[start + j]``). A NaN ``v`` counts none, as the loop
    of compares does.
    """
    sig = types.int64(edges, start, v, mask)

    def codegen(context, builder, signature, args):
        array, first, value, lanes = args
        data = context.make_array(signature.args[0])(context, builder, array).data
        vector = ir.VectorType(ir.DoubleType(), _LANES)
        loaded = builder.load(builder.bitcast(builder.gep(data, [first], inbounds=True), vector.as_pointer()), align=8)
        undef = ir.Constant(vector, ir.Undefined)
        one = builder.insert_element(undef, value, ir.Constant(ir.IntType(32), 0))
        splat = builder.shuffle_vector(one, undef, ir.Constant(ir.VectorType(ir.IntType(32), _LANES), [0] * _LANES))
        bits = builder.bitcast(builder.fcmp_ordered("<=", loaded, splat), ir.IntType(_LANES))
        bits = builder.and_(bits, builder.trunc(lanes, ir.IntType(_LANES)))
        return builder.zext(builder.ctpop(bits), ir.IntType(64))

    return sig, codegen
