"""Gymnasium spaces from the native module's space tuples (conversion only).

The native module describes a space as ``("Discrete", n, start)``,
``("Box", low, high, shape, dtype)``, ``("MultiDiscrete", nvec, start)`` or
``("MultiBinary", n)``; :func:`space_from_native` builds the equal Gymnasium space.
"""

from __future__ import annotations

from typing import Any, Tuple

import numpy as np
from gymnasium import spaces


def space_from_native(desc: Tuple[Any, ...]) -> spaces.Space[Any]:
    """The Gymnasium space described by ``desc``.

    Example:
        >>> space_from_native(("Discrete", 2, 0))
        Discrete(2)
        >>> space_from_native(("Box", [-1.0], [1.0], (1,), "float32"))
        Box(-1.0, 1.0, (1,), float32)
    """
    kind = desc[0]
    if kind == "Discrete":
        _, n, start = desc
        return spaces.Discrete(int(n), start=int(start))
    if kind == "Box":
        _, low, high, shape, dtype = desc
        dt = np.dtype(dtype)
        shape = tuple(int(s) for s in shape)
        return spaces.Box(
            low=np.asarray(low, dtype=dt).reshape(shape),
            high=np.asarray(high, dtype=dt).reshape(shape),
            shape=shape,
            dtype=dt,
        )
    if kind == "MultiDiscrete":
        _, nvec, start = desc
        return spaces.MultiDiscrete(
            np.asarray(nvec, dtype=np.int64), start=np.asarray(start, dtype=np.int64)
        )
    if kind == "MultiBinary":
        _, n = desc
        return spaces.MultiBinary(int(n))
    raise TypeError(f"unknown space kind {kind!r} from rlforge._native")
