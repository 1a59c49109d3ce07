"""Borrowed (non-reference-counted) array views for the compiled integration loops.

Every array that crosses a compiled function boundary or is read out of a NamedTuple is
reference counted by numba: an atomic increment and decrement of its memory-info block.
The flight right-hand side touches ~50 arrays (the packed tree, aerodynamic tables,
actuator parameters and the workspace), and at 40 000 evaluations per 10 s of flight those
atomic operations cost more than the dynamics themselves (measured: an evaluation that
returns at once still cost ~1.2 us; with borrowed views ~0.4 us).

:func:`borrow` returns a view of an array with the same data, shape, strides and type
but no memory-info block, so numba's reference counting of it is a null check. The view
does **not** keep its data alive: it may only be used while the owner is referenced
elsewhere (the caller's arguments, or a local kept alive with :func:`keep_alive` after
the last use of the view), and it must never be returned or stored.
"""

from __future__ import annotations

from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.arrayobj import make_array

__all__ = ["borrow", "keep_alive"]


@intrinsic
def borrow(typingctx, arr):
    """A view of ``arr`` (any numba array) without reference counting (module notes)."""
    if not isinstance(arr, types.Array):
        return None
    sig = arr(arr)

    def codegen(context, builder, signature, args):
        src = make_array(signature.args[0])(context, builder, args[0])
        out = make_array(signature.return_type)(context, builder, src._getvalue())
        out.meminfo = cgutils.get_null_value(out.meminfo.type)
        out.parent = cgutils.get_null_value(out.parent.type)
        return out._getvalue()

    return sig, codegen


@njit(cache=True)
def keep_alive(obj) -> None:
    """No-op that holds a reference to ``obj`` up to this point of the caller's code."""
    return None
