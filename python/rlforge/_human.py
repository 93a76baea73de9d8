"""The window of ``render_mode="human"``: shows rlforge's ``rgb_array`` frames with pygame,
as Gymnasium's classic-control envs do (display only; the frames are drawn in Rust)."""

from __future__ import annotations

import os
import sys
from typing import Any, Optional

import numpy as np
from gymnasium import error


class HumanWindow:
    """A pygame window that shows frames at ``fps`` frames per second.

    The constructor checks what a window needs and raises a clear error when something is
    missing: :class:`gymnasium.error.DependencyNotInstalled` without pygame, and
    :class:`gymnasium.error.Error` without a display. The window opens on the first frame.

    Example:
        >>> window = HumanWindow("CartPole-v1", fps=50)  # doctest: +SKIP
        >>> window.show(env.render())  # doctest: +SKIP
    """

    def __init__(self, title: str, fps: float) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError as e:
            raise error.DependencyNotInstalled(
                'render_mode="human" needs pygame, which is not installed: run '
                '`pip install pygame` (or `pip install "rlforge[human]"`), or use '
                'render_mode="rgb_array" to get the frames as arrays'
            ) from e
        if sys.platform.startswith("linux") and not any(
            os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")
        ):
            raise error.Error(
                'render_mode="human" needs a display, and none of DISPLAY, '
                "WAYLAND_DISPLAY or SDL_VIDEODRIVER is set (SDL_VIDEODRIVER=dummy renders "
                'off screen); use render_mode="rgb_array" to get the frames as arrays'
            )
        self._pygame: Any = pygame
        self._title = title
        self._fps = fps
        self._screen: Optional[Any] = None
        self._clock: Optional[Any] = None

    def show(self, frame: np.ndarray) -> None:
        """Shows an ``(H, W, 3)`` ``uint8`` frame, then waits to keep the frame rate."""
        pg = self._pygame
        height, width = int(frame.shape[0]), int(frame.shape[1])
        if self._screen is None:
            try:
                pg.display.init()
                self._screen = pg.display.set_mode((width, height))
            except pg.error as e:
                raise error.Error(
                    f'render_mode="human" could not open a window: {e}; use '
                    'render_mode="rgb_array" to get the frames as arrays'
                ) from e
            pg.display.set_caption(f"rlforge {self._title}")
            self._clock = pg.time.Clock()
        surface = pg.surfarray.make_surface(np.ascontiguousarray(frame.swapaxes(0, 1)))
        self._screen.blit(surface, (0, 0))
        pg.event.pump()
        assert self._clock is not None
        self._clock.tick(self._fps)
        pg.display.flip()

    def close(self) -> None:
        """Closes the window (a no-op if it never opened or is closed)."""
        if self._screen is not None:
            self._pygame.display.quit()
            self._screen = None
            self._clock = None
