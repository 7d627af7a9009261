#!/usr/bin/env bash
# Commit the state of the running campaign (bench/campaign/live/): finished trials and the last
# checkpoint of each unfinished training. A finished training trial's run/checkpoint.pt is not
# needed again (its agent.pt is the result) and is deleted first.
#   bash bench/campaign/save_live.sh
set -euo pipefail
cd "$(git -C "$(dirname "$0")" rev-parse --show-toplevel)"
for d in bench/campaign/live/*/trials/*/; do
    if [ -f "$d/done.json" ] && [ -f "$d/run/checkpoint.pt" ]; then
        rm -f "$d/run/checkpoint.pt"
    fi
done
git add -A bench/campaign/live
if git diff --cached --quiet -- bench/campaign/live; then
    echo "nothing new in bench/campaign/live"
else
    git commit -q -m "campaign: live sweep state ($(date -u +%H:%M) UTC)" -- bench/campaign/live
    git log --oneline -1
fi
