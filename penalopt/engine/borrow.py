"""Borrowed array views for the engine's compiled loops: no reference counting.

numba counts references to every array a compiled function binds (an argument, a name in an
inlined function, an element of a tuple it unpacks) with an atomic increment and decrement of
the array's counter. Closing one configuration binds some forty arrays (the design's tables,
the work arrays, the mechanism's arguments) several times over: about ninety atomic operations,
a quarter of the time of a Hunt platform pose, and on the counters that every thread of a
shared design touches, so that the threads wait on each other's cache lines.

``borrowed(a)`` is a view of a's data with no owner (a null meminfo): numba's counting is then a
test for null and nothing else. Its owner must outlive it: the kernel makes the views in
``design`` of arrays that ``design`` holds until it returns, and passes only the views down.
"""

from numba import types
from numba.extending import intrinsic
from numba.np.arrayobj import populate_array


@intrinsic
def borrowed(typingctx, arr):  # pragma: no cover - compiled
    """A view of arr (same type, data, shape and strides) with no meminfo."""
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, sig, args):
        src = context.make_array(sig.args[0])(context, builder, value=args[0])
        out = context.make_array(sig.return_type)(context, builder)
        populate_array(out, data=src.data, shape=src.shape, strides=src.strides, itemsize=src.itemsize, meminfo=None)
        return out._getvalue()

    return arr(arr), codegen
