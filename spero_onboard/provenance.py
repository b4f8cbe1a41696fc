"""Where a run came from: the package version, the git commit when run from a checkout, the config hash.

``report.json``, the flight logs' header and the ground health carry these, so that a result can be tied
to the code and the config that made it. The commit is read from the checkout's ``.git`` files (HEAD, the
ref it names, or ``packed-refs``; a worktree's ``.git`` file is followed), never by starting ``git``: it
costs a few file reads, so the daemon's start-up can afford it. Outside a checkout (an installed wheel)
it is None.
"""

from __future__ import annotations

from pathlib import Path

from spero_onboard import __version__

_PACKAGE_DIR = Path(__file__).resolve().parent


def _git_dir(start: Path) -> Path | None:
    """The ``.git`` directory of the checkout holding ``start`` (a worktree's ``gitdir:`` file followed)."""
    for d in (start, *start.parents):
        dot_git = d / ".git"
        if dot_git.is_dir():
            return dot_git
        if dot_git.is_file():
            text = dot_git.read_text(encoding="utf-8", errors="replace").strip()
            if text.startswith("gitdir:"):
                target = Path(text.split(":", 1)[1].strip())
                return target if target.is_absolute() else (d / target).resolve()
            return None
    return None


def _common_dir(git_dir: Path) -> Path:
    """A worktree's refs live in the main repository's directory (``commondir``)."""
    common = git_dir / "commondir"
    if common.is_file():
        target = Path(common.read_text(encoding="utf-8").strip())
        return target if target.is_absolute() else (git_dir / target).resolve()
    return git_dir


def _is_sha(text: str) -> bool:
    return len(text) == 40 and all(c in "0123456789abcdef" for c in text)


def git_commit(start: Path | None = None) -> str | None:
    """The 40-hex commit the checkout holding ``start`` (default: this package) has checked out, or None."""
    try:
        git_dir = _git_dir(start or _PACKAGE_DIR)
        if git_dir is None:
            return None
        head = (git_dir / "HEAD").read_text(encoding="utf-8").strip()
        if _is_sha(head):
            return head  # detached HEAD
        if not head.startswith("ref:"):
            return None
        ref = head.split(":", 1)[1].strip()
        for base in (git_dir, _common_dir(git_dir)):
            ref_file = base / ref
            if ref_file.is_file():
                sha = ref_file.read_text(encoding="utf-8").strip()
                return sha if _is_sha(sha) else None
        packed = _common_dir(git_dir) / "packed-refs"
        if packed.is_file():
            for line in packed.read_text(encoding="utf-8").splitlines():
                parts = line.split()
                if len(parts) == 2 and parts[1] == ref and _is_sha(parts[0]):
                    return parts[0]
    except OSError:
        return None
    return None


def provenance(config_hash: str | None = None) -> dict[str, str | None]:
    """``{"version", "git_commit", "config_hash"}`` for report.json, the logs' header and the ground health."""
    return {"version": __version__, "git_commit": git_commit(), "config_hash": config_hash}
