# Sourced by a bench script for BASELINE_REV: `baseline_worktree NAME REV` checks REV out
# into a temporary git worktree, removed when the script exits, and sets baseline_rev (its
# short hash) and baseline_tree (the checkout). A REV that is not a commit here: exit 2.
baseline_worktree() {
  baseline_rev=$(git rev-parse --verify --short "$2^{commit}") || {
    echo "bench-$1: BASELINE_REV=$2 is not a revision of this repository" >&2; exit 2; }
  baseline_tmp=$(mktemp -d "${TMPDIR:-/tmp}/hhr-$1-baseline.XXXXXX")
  trap 'git worktree remove --force "$baseline_tmp/tree" >/dev/null 2>&1 || true; rm -rf "$baseline_tmp"' EXIT
  git worktree add --detach --quiet "$baseline_tmp/tree" "$baseline_rev" >&2
  baseline_tree=$baseline_tmp/tree
}
