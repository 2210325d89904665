# Sourced with the cargo features a command needs (`source scripts/build.sh -- train hosts`; the
# `--` keeps an empty list from meaning the caller's own arguments): builds
# the workspace's binaries (release) with those and every feature an earlier build of this checkout
# had, so that commands with different needs never rebuild each other's binaries. `train` makes
# sure libtorch is there first (scripts/env.sh). What was built is recorded in target/features.
_sa2co_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_sa2co_record="$_sa2co_root/target/features"
[ "${1:-}" = "--" ] || { echo "usage: source scripts/build.sh -- [FEATURE]..." >&2; return 2; }
shift
_sa2co_features=("$@")
if [ -f "$_sa2co_record" ]; then
    read -ra _sa2co_had < "$_sa2co_record"
    _sa2co_features+=("${_sa2co_had[@]}")
fi
_sa2co_features=($(printf '%s\n' "${_sa2co_features[@]}" | sort -u))
# Learning (sa2co-learn) links libtorch: it is built only with `train`.
_sa2co_lean=(--exclude sa2co-learn)
if [[ " ${_sa2co_features[*]} " == *" train "* ]]; then
    source "$_sa2co_root/scripts/env.sh"
    _sa2co_lean=()
fi
# Every binary of the workspace, resolved as `cargo test --workspace` resolves them, so that the
# tests reuse these: leaving out a member (even the tests' own agent) changes the features of
# shared dependencies (tempfile's turns on bitflags' std) and rebuilds everything above them.
cargo build --release --quiet --manifest-path "$_sa2co_root/Cargo.toml" --workspace "${_sa2co_lean[@]}" --bins \
    --features "$(IFS=,; echo "${_sa2co_features[*]}")" || return
mkdir -p "$_sa2co_root/target"
echo "${_sa2co_features[*]}" > "$_sa2co_record"
