#!/bin/bash
# Interleaved timing of a 10-sweep run of the demo scene in two source trees (studies/results/overhead.md).
# Usage: studies/overhead.sh BEFORE_TREE AFTER_TREE [RUNS]   (each tree: a directory holding mpiforce/;
# run each once first so that numba's cache is warm). Prints total wall, the pooling stage, sampling, load.
set -u
python=${PYTHON:-/work/main/.venv/bin/python}
scene=$(dirname "$0")/../scenes/small.toml
out=$(mktemp -d)
for i in $(seq "${3:-3}"); do
  for tree in "$1" "$2"; do
    start=$(date +%s.%N)
    PYTHONPATH=$tree "$python" -m mpiforce run "$scene" -o "$out/m.h5" --set sampler.sweeps=10 --force 2> "$out/err.txt"
    end=$(date +%s.%N)
    pool=$(grep -o "pooling the chains and their diagnostics ... [0-9.]* s" "$out/err.txt" | grep -o "[0-9.]* s$")
    samp=$(grep -o "([0-9]* steps, [0-9.]* s sampling)" "$out/err.txt" | grep -o "[0-9.]* s sampling")
    echo "$tree total $(echo "$end - $start" | bc) s; pooling $pool; $samp; load $(cut -d' ' -f1 /proc/loadavg)"
  done
done
rm -rf "$out"
