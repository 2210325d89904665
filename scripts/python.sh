# Sourced by scripts/test.sh, and by scripts/sa2co for a `--agent python:…` run: makes sure the
# `sa2co` Python package (python/: PyO3 + maturin) and what its tests and examples use are
# installed in the machine's python3, the way env.sh installs libtorch. Once per machine for the PyPI
# packages; the wheel is rebuilt and reinstalled when the sources it is built from change (a
# hash of python/ and of the Rust crates it links, recorded in the installed package).
# SA2CO_SKIP_PYTHON=1 skips it all.
if [ "${SA2CO_SKIP_PYTHON:-0}" != "1" ]; then
    _sa2co_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
    if ! python3 - <<'PY' 2>/dev/null
import importlib.metadata as m, sys
want = {"maturin": "1.16", "gymnasium": "1.4.0", "stable-baselines3": "2.9.2", "pytest": "", "pandapower": ""}
sys.exit(any(not m.version(k).startswith(v) for k, v in want.items()))
PY
    then
        echo "sa2co: installing maturin, gymnasium, stable-baselines3, pytest and pandapower for python3 (once per machine)" >&2
        python3 -m pip install --quiet "maturin==1.16.*" "gymnasium==1.4.0" "stable-baselines3==2.9.2" pytest pandapower >&2
    fi
    # What the wheel is built from: the package and every workspace crate it links.
    _sa2co_hash="$(cd "$_sa2co_root" && find python/Cargo.toml python/Cargo.lock python/pyproject.toml python/src python/sa2co \
        build sim/src sim/Cargo.toml guard/src guard/Cargo.toml agent/src agent/Cargo.toml ipc/src ipc/Cargo.toml \
        core/src core/Cargo.toml nn/src nn/Cargo.toml solver/src solver/Cargo.toml store/src store/Cargo.toml Cargo.toml \
        -type f \( -name '*.rs' -o -name '*.toml' -o -name '*.py' -o -name 'Cargo.lock' \) ! -name '_build.py' 2>/dev/null \
        | LC_ALL=C sort | xargs sha256sum | sha256sum | cut -c1-16)"
    # Read without importing the package (quicker): the installed _build.py beside a built _core.
    _sa2co_have="$(cd / && python3 -c '
import importlib.util, glob, os, re
s = importlib.util.find_spec("sa2co")
d = os.path.dirname(s.origin)
assert glob.glob(os.path.join(d, "_core*.so"))
print(re.search(r"SOURCE_HASH = \"(\w+)\"", open(os.path.join(d, "_build.py")).read()).group(1))' 2>/dev/null || true)"
    if [ "$_sa2co_have" != "$_sa2co_hash" ]; then
        echo "sa2co: building and installing the sa2co Python package (python/, source hash $_sa2co_hash)" >&2
        printf '# Written by scripts/python.sh: the hash of the sources this build came from.\nSOURCE_HASH = "%s"\n' "$_sa2co_hash" > "$_sa2co_root/python/sa2co/_build.py"
        rm -rf "$_sa2co_root/target/wheels/sa2co-"*.whl
        (cd "$_sa2co_root/python" && CARGO_TARGET_DIR="$_sa2co_root/target" \
            maturin build --release --quiet --interpreter python3 --compatibility linux --auditwheel skip --out "$_sa2co_root/target/wheels" >&2)
        python3 -m pip install --quiet --force-reinstall --no-deps "$_sa2co_root/target/wheels/"sa2co-*.whl >&2
    fi
    unset _sa2co_root _sa2co_hash _sa2co_have
fi
