#!/usr/bin/env bash
# The full test suite, as `pytest` runs it, in two halves at once when network namespaces can be
# made (each half in its own, with its own loopback); otherwise plain `pytest`. Both halves' output
# is printed; it fails if either fails.
set -uo pipefail
cd "$(dirname "$0")/.."
ns_a="patrolbot-ci-a-$$"
ns_b="patrolbot-ci-b-$$"
cleanup() { ip netns del "$ns_a" 2>/dev/null; ip netns del "$ns_b" 2>/dev/null; rm -rf "$work"; }
work="$(mktemp -d "${TMPDIR:-/tmp}/patrolbot-suite.XXXXXX")"
trap cleanup EXIT
if ! { ip netns add "$ns_a" && ip netns add "$ns_b" \
        && ip netns exec "$ns_a" ip link set lo up && ip netns exec "$ns_b" ip link set lo up; } 2>/dev/null; then
    echo "== suite: no network namespaces here; the whole suite in one run"
    exec pytest
fi
python .ci/split_suite.py 2 > "$work/groups" || exit 1
mapfile -t groups < "$work/groups"
echo "== suite: two halves at once (${#groups[0]} and ${#groups[1]} characters of file names)"
start=$(date +%s)
# job control on: the halves run as jobs of their own, so SIGINT is not ignored in them (a shell
# without it starts background commands with SIGINT ignored, and the tests that stop a program with
# Ctrl-C would see a program that cannot be stopped so)
set -m
# shellcheck disable=SC2086  # the file lists are split on purpose
ip netns exec "$ns_a" pytest -p no:cacheprovider ${groups[0]} > "$work/a.log" 2>&1 &
pid_a=$!
# shellcheck disable=SC2086
ip netns exec "$ns_b" pytest -p no:cacheprovider ${groups[1]} > "$work/b.log" 2>&1 &
pid_b=$!
wait "$pid_a"; rc_a=$?
wait "$pid_b"; rc_b=$?
echo "== suite, first half (exit $rc_a)"; cat "$work/a.log"
echo "== suite, second half (exit $rc_b)"; cat "$work/b.log"
echo "== suite: both halves in $(( $(date +%s) - start )) s"
[ "$rc_a" -eq 0 ] && [ "$rc_b" -eq 0 ]
