#!/bin/sh
# Every measurement of README.md, in the order it was made, with the `python` of the active
# environment (smcbench installed with its [plot] extra, and hmmlearn). Several hours on 2 cores.
# Then `summarize.py` renders README.md from REPORT.template.md.
set -e
cd "$(dirname "$0")"
P=python
mkdir -p results/wall results/std
for s in flat relief relief-noise0.003 relief-noise relief-noise0.02 sweep0-1; do
    $P wall_measure.py $s 0 1 2 > results/wall/$s.log 2>&1
done
$P adversary.py relief 0 1 2 > results/wall/adversary-relief.log 2>&1
$P adversary.py relief-noise0.003 0 1 2 > results/wall/adversary-relief-noise0.003.log 2>&1
$P adversary.py flat 0 > results/wall/adversary-flat.log 2>&1
for d in objects retina retina-noise wall; do
    $P std_measure.py $d 0 1 2 > results/std/$d.log 2>&1
done
$P retina_graded.py 0 1 2 > results/retina_graded.log 2>&1
$P bound_sweep.py > results/bound_sweep.log 2>&1
$P determinism_check.py > results/determinism.log 2>&1
$P hmm_explore.py > results/hmm_explore.log 2>&1
$P plot_curves.py
$P summarize.py
