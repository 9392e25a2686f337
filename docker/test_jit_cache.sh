#!/usr/bin/env bash
# Check that docker/run clears a form the FFCx JIT cache holds half-compiled (a .c without its
# .c.cached marker, left by a run killed while compiling) once it is stale, and leaves alone a
# fresh one (another process may be compiling it) and a compiled one.  Run by .ci/run.
set -uo pipefail
cd "$(dirname "$0")/.."
dir="/tmp/fenics_hom_jit_check_$$"
mkdir -p "$dir"
stale="$dir/libffcx_forms_stale.c"; fresh="$dir/libffcx_forms_fresh.c"
done_="$dir/libffcx_forms_done.c"
touch -d '1 hour ago' "$stale" "$done_"
touch "$fresh" "$done_.cached"
FENICS_HOM_JIT_DIR="$dir" docker/run true
fail=0
[ -e "$stale" ] && { echo "jit cache: the stale half-compiled form was kept"; fail=1; }
[ -e "$fresh" ] || { echo "jit cache: a fresh half-compiled form was removed"; fail=1; }
[ -e "$done_" ] || { echo "jit cache: a compiled form was removed"; fail=1; }
[ "$fail" = 0 ] && echo "jit cache: stale half-compiled forms cleared, others kept"
rm -rf "$dir"
exit $fail
