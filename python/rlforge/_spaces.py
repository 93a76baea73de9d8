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


def space_to_native(space: spaces.Space[Any], field: str = "space") -> Tuple[Any, ...]:
    """The tuple the native module reads for ``space`` (the inverse of
    :func:`space_from_native`): ``Discrete``, ``Box`` (float32/float64; integer boxes are
    read as float32), ``MultiDiscrete`` (1-D) and ``MultiBinary`` (1-D).

    Raises:
        TypeError: a space rlforge's agents do not take (``Dict``, ``Tuple``, ...).

    Example:
        >>> space_to_native(spaces.Discrete(3, start=1))
        ('Discrete', 3, 1)
    """
    if isinstance(space, spaces.Discrete):
        return ("Discrete", int(space.n), int(space.start))
    if isinstance(space, spaces.Box):
        dtype = "float64" if space.dtype == np.float64 else "float32"
        return (
            "Box",
            [float(x) for x in np.asarray(space.low, dtype=np.float64).ravel()],
            [float(x) for x in np.asarray(space.high, dtype=np.float64).ravel()],
            tuple(int(s) for s in space.shape),
            dtype,
        )
    if isinstance(space, spaces.MultiDiscrete) and len(space.nvec.shape) == 1:
        return (
            "MultiDiscrete",
            [int(n) for n in space.nvec],
            [int(s) for s in space.start],
        )
    if isinstance(space, spaces.MultiBinary) and np.ndim(space.n) == 0:
        return ("MultiBinary", int(space.n))
    raise TypeError(
        f"{field} {space}: expected a Discrete, Box, 1-D MultiDiscrete or 1-D MultiBinary "
        "space (rlforge's agents take flat observations and actions)"
    )
