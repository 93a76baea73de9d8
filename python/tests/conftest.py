"""Shared set-up: a headless pygame display, so render_mode="human" runs in CI."""

import os

# SDL's off-screen driver: a "human" window without a screen (a real display is used when
# the caller sets SDL_VIDEODRIVER or runs under one).
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pytest  # noqa: E402

import rlforge  # noqa: E402

ENV_IDS = [s["id"] for s in rlforge.list_envs()]


@pytest.fixture(params=ENV_IDS)
def env_id(request: pytest.FixtureRequest) -> str:
    """Every registered id."""
    return request.param
