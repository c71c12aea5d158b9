#!/bin/bash
# The lease experiment of docs/reliability.md ("The link cut"): A in one namespace, B and C in
# another (DIAL_D=1: and D beside A, which B dials), the veth cut 4 s in; B.txt shows whether B
# still hears C after A's lease expired.
# Usage (root): bash tests/reliability/zenoh_lease/run.sh OUTDIR
OUT=${1:-.}; mkdir -p "$OUT"; set -x
P=zc-pc-$$; R=zc-rb-$$
ip netns add $P; ip netns add $R
ip link add eth-pc netns $P type veth peer name eth-robot netns $R
ip -n $P addr add 192.0.2.10/24 dev eth-pc; ip -n $R addr add 192.0.2.20/24 dev eth-robot
for n in $P $R; do ip -n $n link set lo up; done
ip -n $P link set eth-pc up; ip -n $R link set eth-robot up
PY=${PYTHON:-$(dirname "$0")/../../../.venv/bin/python}
ip netns exec $P $PY $(dirname "$0")/peer.py A 30 > $OUT/A.txt 2>&1 &
A=$!
D=
if [ -n "$DIAL_D" ]; then
  ip netns exec $P $PY $(dirname "$0")/peer.py D 30 > $OUT/D.txt 2>&1 &
  D=$!
fi
ip netns exec $R $PY $(dirname "$0")/peer.py B 16 > $OUT/B.txt 2>&1 &
B=$!
ip netns exec $R $PY $(dirname "$0")/peer.py C 16 > $OUT/C.txt 2>&1 &
C=$!
sleep 4
date +%s.%N; ip -n $P link set eth-pc down; ip -n $R link set eth-robot down
sleep 14
kill $A $B $C $D 2>/dev/null
wait
ip netns del $P; ip netns del $R
