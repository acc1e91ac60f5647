#!/bin/bash
cd /work/wt/ray
C="--algo ppo --env RCC-3R-Reach-v0 --safety-filter rcc --timesteps 40960 --eval-freq 100000000 --eval-episodes 1 --final-eval-episodes 1 --seed 0 --overwrite"
for rep in 1 2; do
  for mode in sb3 rllib rllib1; do
    case $mode in sb3) extra="--no-progress-bar";; rllib) extra="--backend rllib";; rllib1) extra="--backend rllib --env-runners 1";; esac
    load=$(cut -d' ' -f1 /proc/loadavg)
    s=$(date +%s.%N)
    PYTHONPATH=$PWD /work/wt/venv-ray/bin/python -m train $C $extra --out runs/cluster/train-$mode-$rep > runs/cluster/train-$mode-$rep.log 2>&1
    rc=$?
    e=$(date +%s.%N)
    python3 -c "
import json; m=json.load(open('runs/cluster/train-$mode-$rep/metrics.json'))
print('$mode rep=$rep rc=$rc cmd_wall_s=%.1f' % ($e - $s), 'timesteps', m['timesteps'], 'learn_wall_s', m['wall_clock_s'], 'steps_per_s', m.get('env_steps_per_s') or m.get('fps'), 'train_viol', m['violations_train'], 'load_before=$load load_after='+open('/proc/loadavg').read().split()[0])"
  done
done
