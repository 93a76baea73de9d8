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


REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture(scope="session")
def rlforge_bin() -> str:
    """The CLI binary: $RLFORGE_BIN (scripts/check passes the one `cargo test` built), else
    `cargo build --release -p rlforge-cli`'s."""
    import subprocess

    path = os.environ.get("RLFORGE_BIN")
    if path:
        return path
    subprocess.run(
        ["cargo", "build", "--release", "--locked", "-q", "-p", "rlforge-cli"],
        cwd=REPO,
        check=True,
    )
    return os.path.join(REPO, "target", "release", "rlforge")
