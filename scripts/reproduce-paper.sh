#!/usr/bin/env bash
# Regenerates results/paper/: the runs behind the paper's Tables I–III, their comparison tables
# and the figures. About 4 minutes on a 2-core machine. Run from anywhere, after `pip install -e .`.
set -euo pipefail
cd "$(dirname "$0")/.."
out=results/paper
runs=$out/runs
rm -rf "$runs" "$out/figures"
mkdir -p "$runs" "$out/figures"
for study in ejector-torque ejector-velocity hunt hunt-ga hunt-es; do
  echo "== $study" >&2
  penalopt run "configs/$study.yaml" --out "$runs/$study" -q
done
# the paper's GA followed by a Nelder–Mead polish from its best design (not in the paper)
penalopt run configs/hunt-ga.yaml --set optimizer.polish=true --out "$runs/hunt-ga-polish" -q
penalopt compare "$runs/ejector-torque" "$runs/ejector-velocity" --paper table1 --out "$out/table1.md"
penalopt compare "$runs/hunt" --paper table3 --out "$out/table2.md"
penalopt compare "$runs/hunt" "$runs/hunt-ga" "$runs/hunt-es" "$runs/hunt-ga-polish" --paper table3 --out "$out/table3.md"
penalopt compare "$runs"/* --format csv --out "$out/all-runs.csv"
penalopt plot "$runs/hunt" "$runs/hunt-ga" "$runs/hunt-es" "$runs/hunt-ga-polish" --kind convergence --x evaluations --paper table3 --out "$out/figures/hunt"
penalopt plot "$runs/hunt" --kind design --out "$out/figures/hunt"
penalopt plot "$runs/hunt" --kind slice --out "$out/figures/hunt"
penalopt plot "$runs/ejector-torque" "$runs/ejector-velocity" --kind design --out "$out/figures/ejector"
penalopt plot "$runs/ejector-torque" --kind slice --out "$out/figures/ejector"
# the evaluation journals are large (one row per evaluation) and are not committed
find "$runs" -name evaluations.csv -delete
echo "results in $out" >&2
