"""Provenance: the git commit is read from the checkout's own files (HEAD, loose ref, packed-refs, worktree)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from spero_onboard import __version__
from spero_onboard.provenance import git_commit, provenance

pytestmark = pytest.mark.unit

SHA_A = "a" * 40
SHA_B = "0123456789abcdef0123456789abcdef01234567"


def _repo(tmp_path: Path) -> Path:
    git = tmp_path / "repo" / ".git"
    (git / "refs" / "heads").mkdir(parents=True)
    return git


def test_loose_ref(tmp_path: Path) -> None:
    git = _repo(tmp_path)
    (git / "HEAD").write_text("ref: refs/heads/main\n")
    (git / "refs" / "heads" / "main").write_text(SHA_A + "\n")
    (git.parent / "pkg").mkdir()
    assert git_commit(git.parent / "pkg") == SHA_A


def test_packed_ref_and_detached_head(tmp_path: Path) -> None:
    git = _repo(tmp_path)
    (git / "HEAD").write_text("ref: refs/heads/main\n")
    (git / "packed-refs").write_text(f"# pack-refs with: peeled\n{SHA_B} refs/heads/main\n")
    assert git_commit(git.parent) == SHA_B
    (git / "HEAD").write_text(SHA_A + "\n")
    assert git_commit(git.parent) == SHA_A


def test_worktree_file_and_no_checkout(tmp_path: Path) -> None:
    git = _repo(tmp_path)
    (git / "refs" / "heads" / "topic").write_text(SHA_B + "\n")
    wt_git = git / "worktrees" / "wt"
    wt_git.mkdir(parents=True)
    (wt_git / "HEAD").write_text("ref: refs/heads/topic\n")
    (wt_git / "commondir").write_text("../..\n")
    wt = tmp_path / "wt"
    wt.mkdir()
    (wt / ".git").write_text(f"gitdir: {wt_git}\n")
    assert git_commit(wt) == SHA_B
    bare = tmp_path / "plain"
    bare.mkdir()
    assert git_commit(bare) is None  # the temp dir lies in no checkout


def test_this_checkout_matches_git() -> None:
    root = Path(__file__).resolve().parents[2]
    try:
        want = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, check=True, timeout=10
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pytest.skip("git is not available, or this is not a checkout")
    assert git_commit() == want
    assert provenance("cafe") == {"version": __version__, "git_commit": want, "config_hash": "cafe"}
