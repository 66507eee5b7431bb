#!/usr/bin/env bash
# The acceptance figures of the shipped weights: the detection metric on every held-out scene of the
# training data and on scenes of the test objects, and success rates in physics against the oracle and
# the heuristic on the same seeds (reduced quota: QUOTA successes per object instead of the papers' 10).
# Results under results/eval/; the evaluation scenes are made here (test objects may not be trained on).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
QUOTA=${QUOTA:-3}
mkdir -p results/eval
for set in known unknown; do
  [ -f "data/eval_$set/dataset.json" ] && [ -d "data/eval_$set/scenes" ] ||
    $PY -m harness dataset generate --set $set --scenes 150 --seed 1 --out data/eval_$set --workers 2 --evaluation-only
done
for net in affga triangle rectangle; do
  # The held-out scenes of the data the network was trained on, as its card records it.
  trained_on=$($PY -c "import json, sys; print(json.load(open(sys.argv[1]))['data'])" policies/weights/$net.card.json)
  for data in "$trained_on --split val" "data/eval_known" "data/eval_unknown"; do
    $PY -m harness evaluate --policy $net --data $data | tee -a results/eval/detection.txt
  done
done
for protocol in single clutter10; do
  for pair in affga:three-finger triangle:three-finger rectangle:parallel oracle:three-finger oracle:parallel \
              heuristic:three-finger heuristic:parallel; do
    policy=${pair%%:*}; gripper=${pair##*:}
    out=results/eval/$protocol-$policy-$gripper
    [ -f "$out/summary.csv" ] && continue
    $PY -m harness run --protocol $protocol --policy $policy --gripper $gripper --workers 2 \
      --override successes_per_object=$QUOTA --out "$out" $([ -d "$out" ] && echo --resume)
  done
done
