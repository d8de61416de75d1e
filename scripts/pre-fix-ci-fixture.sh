#!/usr/bin/env bash
# Regenerates tests/fixtures/ci-pre-fix-learner: the CI sweep (scenarios/ci.toml of this checkout)
# run by the learner before the conformance fixes of issue #12 (commit 62e8f1f: the masking
# gradient through the demonstrations lost to dfdx's slice backward, the elementwise L_IRL, the
# demo-instruction contrast set). tests/check.rs checks that `mirl check` fails these results in
# the Masked IRL checks. Builds that commit in a temporary worktree (its own target directory:
# sharing this one makes cargo mistake the old workspace crates for fresh ones).
#
#   scripts/pre-fix-ci-fixture.sh [COMMIT]
set -euo pipefail
cd "$(dirname "$0")/.."
commit="${1:-62e8f1f}"
work="$(mktemp -d)"
trap 'git worktree remove --force "$work/src" >/dev/null 2>&1 || true; rm -rf "$work"' EXIT
git worktree add --detach "$work/src" "$commit" >/dev/null
cargo build --release --bin mirl --manifest-path "$work/src/Cargo.toml" \
    --target-dir "$work/target"
"$work/target/release/mirl" sweep --scenario scenarios/ci.toml --out "$work/out"
fixture=tests/fixtures/ci-pre-fix-learner
rm -rf "$fixture/runs"
mkdir -p "$fixture/runs"
cp "$work/out/runs/"*.json "$fixture/runs/"
echo "$(ls "$fixture/runs" | wc -l) result files of commit $commit in $fixture/runs"
