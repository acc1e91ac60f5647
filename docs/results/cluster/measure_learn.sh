#!/bin/bash
cd /work/wt/ray
C="--algo ppo --env RCC-3R-Reach-v0 --safety-filter rcc --timesteps 409600 --eval-freq 102400 --eval-episodes 20 --final-eval-episodes 50 --seed 0 --overwrite"
PYTHONPATH=$PWD /work/wt/venv-ray/bin/python -m train $C --backend rllib --out runs/cluster/learn-rllib > runs/cluster/learn-rllib.log 2>&1
PYTHONPATH=$PWD /work/wt/venv-ray/bin/python -m train $C --no-progress-bar --out runs/cluster/learn-sb3 > runs/cluster/learn-sb3.log 2>&1
echo done
