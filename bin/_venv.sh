# Sourced by bin/* scripts: make sure .venv exists and holds quadsitl (editable) with EXTRAS.
# Re-installs only when pyproject.toml changed since the last install.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PY="$VENV/bin/python"
ensure_venv() {
    local extras="${1:-}"
    local stamp="$VENV/.installed${extras:+-$extras}"
    if [[ ! -x "$PY" ]]; then
        echo "quadsitl: creating $VENV (first run only)" >&2
        python3 -m venv "$VENV"
        "$PY" -m pip install -qq --upgrade pip >&2
    fi
    if [[ ! -f "$stamp" || "$ROOT/pyproject.toml" -nt "$stamp" ]]; then
        echo "quadsitl: installing quadsitl${extras:+[$extras]} into .venv" >&2
        "$PY" -m pip install -qq -e "$ROOT${extras:+[$extras]}" >&2
        touch "$stamp"
    fi
}
