# Sourced by scripts/*: make (once) and enter the project's virtualenv with every extra installed.
# SPERO_VENV picks another location (CI uses its own); the install is skipped when pyproject.toml is unchanged.
VENV="${SPERO_VENV:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/.venv}"
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
# shellcheck disable=SC1091
source "$VENV/bin/activate"
_stamp="$VENV/.spero-installed"
_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ ! -f "$_stamp" ] || [ "$_root/pyproject.toml" -nt "$_stamp" ]; then
    echo "installing spero-onboard and its extras into $VENV ..." >&2
    python -m pip install -q --disable-pip-version-check --upgrade pip >/dev/null
    python -m pip install -q --disable-pip-version-check -e "$_root[analysis,dev]"
    touch "$_stamp"
fi
# Bytecode for the project's own modules (pip compiles site-packages, not an editable install's sources). This
# machine sets PYTHONDONTWRITEBYTECODE, so nothing is cached at import: without this every `spero-onboard run`
# compiles the whole daemon again (start-up, docs/performance.md). Up to date it only compares mtimes.
python -m compileall -q "$_root/spero_onboard" "$_root/sim" >/dev/null || true
# The sim's arithmetic-heavy modules compiled with mypyc (sim/native.py), rebuilt only when a source changed; without
# a compiler the sim runs its Python sources (the same flights, about a third slower per tick).
python "$_root/scripts/build_sim_native.py" --if-stale || echo "warning: the sim's native modules were not built" >&2
