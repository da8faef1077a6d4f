"""Where the tests find the real trajectories and the `slamboard` binary.

SLAMBOARD_REAL_DATA (default: ../shared/data/real beside the repository) and SLAMBOARD_BIN
(default: target/debug/slamboard, which `cargo test` builds). Missing ones fail the tests:
nothing here is skipped.
"""

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def data() -> Path:
    path = Path(os.environ.get("SLAMBOARD_REAL_DATA", REPO.parent / "shared" / "data" / "real"))
    assert path.is_dir(), f"the real trajectories must be at {path} (SLAMBOARD_REAL_DATA)"
    return path


@pytest.fixture(scope="session")
def binary() -> Path:
    path = Path(os.environ.get("SLAMBOARD_BIN", REPO / "target" / "debug" / "slamboard"))
    assert path.is_file(), f"the slamboard binary must be at {path} (SLAMBOARD_BIN; cargo build)"
    return path
