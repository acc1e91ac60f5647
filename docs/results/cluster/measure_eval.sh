#!/bin/bash
# Sequential vs Ray for the issue's grid (10 episodes) and the same grid with 100 episodes.
cd /work/wt/ray
R=runs/cluster
G="--env RCC-3R-Reach-v0,RCC-7R-Wall-v0 --filter none,rcc --agent reckless,random --seed 0"
run() {  # name, args...
  local name=$1; shift
  local load=$(cut -d' ' -f1 /proc/loadavg); local s=$(date +%s.%N)
  /work/wt/venv-ray/bin/rcc-gym eval "$@" --out $R/$name.json > $R/$name.log 2>&1; local rc=$?
  local e=$(date +%s.%N)
  echo "$name rc=$rc wall_s=$(echo "$e - $s" | bc) load_before=$load load_after=$(cut -d' ' -f1 /proc/loadavg)"
}
for rep in 1 2; do
  run seq10-$rep $G --episodes 10
  run ray10-$rep $G --episodes 10 --ray
done
RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 /work/wt/venv-ray/bin/ray start --head --block --node-ip-address=127.0.0.1 --num-cpus=2 --include-dashboard=false --disable-usage-stats > $R/ray_head.log 2>&1 &
HEAD=$!
sleep 25
for rep in 1 2; do
  RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 run auto10-$rep $G --episodes 10 --ray auto
done
run seq100 $G --episodes 100
RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 run auto100 $G --episodes 100 --ray auto
kill $HEAD; wait $HEAD; rm -f /tmp/ray/ray_current_cluster
echo head stopped
