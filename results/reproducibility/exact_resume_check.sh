#!/usr/bin/env bash
# End-to-end check of an exact resume after a SIGKILL, through the command line, on the state grid's env and preset:
# MiniTouch/OpeningState-v2, ToC, --preset state, 1,400 + 300 steps, a checkpoint due every 500 steps. One run goes
# through; the other is killed (kill -9) 5 s after its first checkpoint from step 1,000 on (where learning starts;
# the Opening episodes run 200 steps unless the door opens, so the checkpoint falls at an episode's end) and resumed
# with --resume. A third run is stopped with `sb3-toc stop` once it has logged 5 episodes, and resumed. Prints
# whether metrics.csv and the final weights are the same as the first run's.
#
#   bash results/reproducibility/exact_resume_check.sh [WORKDIR]      (with the project's venv active; about 3 minutes on one core;
#                                                     WORKDIR: a new temporary folder unless given)
set -u
work=${1:-$(mktemp -d)}
mkdir -p "$work" && cd "$work" && rm -rf ref killed stopped
args="--env MiniTouch/OpeningState-v2 --method toc --preset state --explore-steps 1400 --total-steps 1700
      --checkpoint-freq 500 --no-progress-bar"
# shellcheck disable=SC2086
sb3-toc train $args --logdir ref --run-name run > ref.log 2>&1 || { echo "the reference run failed: $work/ref.log"; exit 1; }
# shellcheck disable=SC2086
sb3-toc train $args --logdir killed --run-name run > killed.log 2>&1 &
pid=$!
step=0
state=killed/run/checkpoint/state.json
while [ "$step" -lt 1000 ]; do
    sleep 0.5
    [ -f "$state" ] && step=$(python -c "import json; print(json.load(open('$state'))['num_timesteps'])" 2>/dev/null || echo 0)
done
sleep 5
kill -9 "$pid"
wait "$pid" 2>/dev/null
files=$(python -c "import json; print(sorted(json.load(open('$state'))['files']))")
echo "killed 5 s after the checkpoint at step $step ($files)"
# shellcheck disable=SC2086
sb3-toc train $args --logdir killed --run-name run --resume > resumed.log 2>&1 || { echo "the resume failed: $work/resumed.log"; exit 1; }
# shellcheck disable=SC2086
sb3-toc train $args --logdir stopped --run-name run > stopped.log 2>&1 &
pid=$!
while [ ! -f stopped/run/metrics.csv ] || [ "$(wc -l < stopped/run/metrics.csv)" -lt 6 ]; do sleep 0.5; done
sb3-toc stop stopped/run > /dev/null
wait "$pid"
echo "stopped with sb3-toc stop: exit $?, $(grep '^stopped:' stopped.log | cut -c1-160)"
# shellcheck disable=SC2086
sb3-toc train $args --logdir stopped --run-name run --resume > stopped_resumed.log 2>&1 || { echo "the resume failed"; exit 1; }
rows=$(($(wc -l < ref/run/metrics.csv) - 1))
for other in killed stopped; do
    if cmp -s ref/run/metrics.csv $other/run/metrics.csv; then same="the same bytes ($rows rows)"; else same="DIFFERENT"; fi
    echo "$other, then resumed: metrics.csv $same"
done
python - <<'PY'
import torch as th

from sb3_toc import SharedEncoderSAC

ref = SharedEncoderSAC.load("ref/run/final/model.zip", device="cpu").policy.state_dict()
for other in ("killed", "stopped"):
    resumed = SharedEncoderSAC.load(f"{other}/run/final/model.zip", device="cpu").policy.state_dict()
    same = all(th.equal(ref[name], resumed[name]) for name in ref)
    print(f"{other}, then resumed: final weights {'the same' if same else 'DIFFERENT'} ({len(ref)} tensors)")
PY
cat resumed.log stopped_resumed.log | grep -i "warn" || echo "no warning in the resumes' logs"
