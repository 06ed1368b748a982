"""Shared fixtures: the `nashformer` command (the reference every function is checked
against), the real WOMD files of ../shared/data, and scenes generated for the session.

The command is `$NASHFORMER_BIN`, else the workspace's target/debug or target/release
build (`cargo build`, or `cargo test` as CI runs it). The real files are under
`$NASHFORMER_SHARED_DATA`, else the first `shared/data` beside an ancestor of this
directory. Where either is missing the tests that need it are skipped with the reason,
except under CI (`CI=true`), where that is a failure.
"""

import json
import os
import subprocess
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
WORKSPACE = HERE.parents[2]


def under_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def missing(why: str):
    """Skips the test with `why`; under CI fails it instead."""
    if under_ci():
        pytest.fail(f"{why}; under CI this is a failure")
    pytest.skip(why)


def _find_cli():
    given = os.environ.get("NASHFORMER_BIN")
    if given:
        return Path(given) if Path(given).is_file() else None
    for profile in ("debug", "release"):
        candidate = WORKSPACE / "target" / profile / "nashformer"
        if candidate.is_file():
            return candidate
    return None


@pytest.fixture(scope="session")
def cli():
    """Runs `nashformer ARGS...` and returns its stdout (stderr shown on failure)."""
    binary = _find_cli()
    if binary is None:
        missing("the nashformer command is not built (cargo build, or set NASHFORMER_BIN)")

    def run(*args, parse_json=False):
        done = subprocess.run([str(binary), *map(str, args)], capture_output=True, text=True)
        if done.returncode != 0:
            raise AssertionError(f"nashformer {' '.join(map(str, args))} failed:\n{done.stderr}")
        return json.loads(done.stdout) if parse_json else done.stdout

    return run


def _shared_dir():
    given = os.environ.get("NASHFORMER_SHARED_DATA")
    if given:
        return Path(given) if Path(given).is_dir() else None
    for ancestor in HERE.parents:
        candidate = ancestor / "shared" / "data"
        if (candidate / "README.md").is_file():
            return candidate
    return None


@pytest.fixture(scope="session")
def shared_file():
    """The path of a file under the shared data directory (skips where it is missing)."""

    def find(relative: str) -> Path:
        base = _shared_dir()
        path = base / relative if base else None
        if path is None or not path.is_file():
            missing(f"shared data file {relative} not found (set NASHFORMER_SHARED_DATA or place the data in ../shared/data)")
        return path

    return find


@pytest.fixture(scope="session")
def generated(cli, tmp_path_factory):
    """A directory of 12 built-in benchmark scenes (seed 5) with their labels."""
    out = tmp_path_factory.mktemp("generated")
    cli("generate", "--scenes", 12, "--seed", 5, "--out", out, "--overwrite")
    return out


@pytest.fixture(scope="session")
def shard(generated):
    """The generated scenes' one TFRecord file."""
    (path,) = sorted(generated.glob("*.tfrecord"))
    return path
