#!/bin/bash
# run3d.sh DP TMAX THREADS OUTDIR [TOUT]
#
# Generates the 3D Lobovsky dam break (mkcase3d + mkxml3d.py, this directory) at particle
# spacing DP in OUTDIR and runs the DualSPHysics 5.4 CPU solver on it:
#   DualSPHysics5.4CPU_linux64 OUTDIR/Lob3D OUTDIR/out -cpu -ompthreads:THREADS -svtimers:1
# then prints the solver's steps, particle counts and wall time, and last a SUMMARY line with
# the fields of the 2D peer's run.sh (../shared/peers/dualsphysics/run.sh).
# OUTDIR/Lob3D.* and OUTDIR/out are overwritten.
#   TOUT   interval between PART outputs in seconds (default 0.01, as in the official example).
# Environment:
#   DSPH_ROOT  build root with bin/ and src_tree/ (default /tmp/dsph); mkcase3d is built into
#              $DSPH_ROOT/bin by this directory's Makefile when missing or older than its source
#   DSPH_BIN   solver binary (default $DSPH_ROOT/bin/DualSPHysics5.4CPU_linux64)
#   DSPH_EXTRA extra solver options, appended after the fixed ones (default none)
# To run at low priority, prefix the whole script: nice -n 19 ./run3d.sh 0.03 0.02 2 /tmp/dsph/runs/3d
set -euo pipefail

if [ $# -lt 4 ]; then
  echo "usage: $0 DP TMAX THREADS OUTDIR [TOUT]" >&2
  exit 2
fi
DP=$1; TMAX=$2; THREADS=$3; OUTDIR=$4; TOUT=${5:-0.01}
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
DSPH_ROOT=${DSPH_ROOT:-/tmp/dsph}
DSPH_BIN=${DSPH_BIN:-$DSPH_ROOT/bin/DualSPHysics5.4CPU_linux64}
MKCASE=$DSPH_ROOT/bin/mkcase3d
TEMPLATE=${TEMPLATE:-$DSPH_ROOT/src_tree/examples/main/01_DamBreak/CaseDambreak_Def.xml}
NAME=Lob3D

make -s -C "$HERE" DSPH_ROOT="$DSPH_ROOT" >&2 || { echo "run3d.sh: building mkcase3d failed" >&2; exit 1; }
for f in "$DSPH_BIN" "$MKCASE" "$TEMPLATE"; do
  [ -e "$f" ] || { echo "run3d.sh: missing $f (build DualSPHysics first: ../shared/peers/dualsphysics/build.sh)" >&2; exit 1; }
done

mkdir -p "$OUTDIR"
OUTDIR=$(cd "$OUTDIR" && pwd)
rm -rf "$OUTDIR/out"

echo "== generating case: dp=$DP TimeMax=$TMAX TimeOut=$TOUT in $OUTDIR"
"$MKCASE" -dp:"$DP" -dir:"$OUTDIR" -name:$NAME
python3 "$HERE/mkxml3d.py" --case "$OUTDIR/$NAME" --tmax "$TMAX" --tout "$TOUT" --template "$TEMPLATE"

CMD=("$DSPH_BIN" "$OUTDIR/$NAME" "$OUTDIR/out" -cpu -ompthreads:"$THREADS" -svtimers:1)
# shellcheck disable=SC2206
[ -n "${DSPH_EXTRA:-}" ] && CMD+=($DSPH_EXTRA)
echo "== running: ${CMD[*]}"
echo "   (full solver log: $OUTDIR/run.log and $OUTDIR/out/Run.out)"
TIMEF="$OUTDIR/time.txt"
T0=$(date +%s.%N)
set +e
if [ -x /usr/bin/time ]; then
  /usr/bin/time -v -o "$TIMEF" "${CMD[@]}" > "$OUTDIR/run.log" 2>&1
else
  "${CMD[@]}" > "$OUTDIR/run.log" 2>&1
fi
RC=$?
set -e
T1=$(date +%s.%N)
WALL=$(awk -v a="$T0" -v b="$T1" 'BEGIN{printf "%.2f", b-a}')

LOG="$OUTDIR/out/Run.out"; [ -f "$LOG" ] || LOG="$OUTDIR/run.log"
echo "== solver exit code: $RC"
grep -E "^(Threads by host|RunMode|\*\*Initial state|MapRealPos\(final\))" "$LOG" || true
grep -E "^Particles of simulation|^Excluded particles|^Total Runtime|^Simulation Runtime|^Runtime per physical second|^Steps per second|^Steps of simulation|^PART files|^Maximum number of particles|^CPU Memory" "$LOG" || true
if [ -f "$TIMEF" ]; then
  grep -E "Elapsed \(wall clock\)|Maximum resident set size|Percent of CPU" "$TIMEF" | sed 's/^\s*/\/usr\/bin\/time: /'
fi
# one line: dp, threads, TimeMax, steps, particles, excluded, the solver's runtime, wall time
field() { grep -E "$1" "$LOG" | sed "$2" || true; }
STEPS=$(field "^Steps of simulation" 's/.*: *//; s/,//g')
NP=$(field "^Particles of simulation \(initial\)" 's/.*: *//; s/,//g')
NOUT=$(field "^Excluded particles\.\." 's/.*: *//; s/,//g')
TSIM=$(field "^Simulation Runtime" 's/.*: *//; s/ sec.*//')
echo "SUMMARY dp=$DP threads=$THREADS TimeMax=$TMAX steps=${STEPS:-?} particles=${NP:-?} excluded=${NOUT:-?} solver_sim_runtime_s=${TSIM:-?} wall_s=$WALL rc=$RC"
exit $RC
