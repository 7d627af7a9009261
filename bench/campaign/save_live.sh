#!/usr/bin/env bash
# Commit the state of the running campaign (bench/campaign/live/): finished trials and the last
# checkpoint of each unfinished training. A finished trial keeps what a resumed sweep or a
# shipped agent needs: done.json (its result and parameters), its training run (run/: agent.pt,
# config, log) and a learned attack's adversary (adversary.pt, director.pt). Deleted first, as
# not needed again: a finished training's run/checkpoint.pt, and a finished attack's scratch
# (Robust Sarsa's Q networks, Snooping's imitator, adversary histories, attack.json, which
# done.json repeats, the trial's attempt log, and spec.json: done.json holds its parameters, a
# finished trial is never run again, and the driver writes spec.json only before running one);
# a trial that never saved any state is left out whole.
#   bash bench/campaign/save_live.sh
set -euo pipefail
cd "$(git -C "$(dirname "$0")" rev-parse --show-toplevel)"
for d in bench/campaign/live/*/trials/*/; do
    if [ -f "$d/done.json" ]; then
        rm -f "$d/run/checkpoint.pt" "$d/log.txt" "$d/attempts.jsonl" "$d/spec.json"
        if [ -d "$d/attack" ]; then
            find "$d/attack" -type f \( -name 'rs_q_*.pt' -o -name 'imitator.pt' \
                -o -name '*_history.json' -o -name 'attack.json' \) -delete
        fi
    fi
done
# a trial that never saved any state (no done.json, no run/ or attack/ folder: its spec.json and
# attempt log only) is written again by the driver when it reaches the trial
for d in bench/campaign/live/*/trials/*/; do
    if [ ! -f "$d/done.json" ] && [ ! -d "$d/run" ] && [ ! -d "$d/attack" ]; then
        rm -rf "$d"
    fi
done
git add -A bench/campaign/live
if git diff --cached --quiet -- bench/campaign/live; then
    echo "nothing new in bench/campaign/live"
else
    git commit -q -m "campaign: live sweep state ($(date -u +%H:%M) UTC)" -- bench/campaign/live
    git log --oneline -1
fi
