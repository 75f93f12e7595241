#!/bin/bash
# The variants study of docs/ppo.md ("Human constraints: which make a learned rider ride like a person?").
# Each variant is train/ppo.yaml (the shipped rider's config) plus one constraint; "humanlike" is
# train/humanlike.yaml. Usage: train/humanlike_study.sh SEED [VARIANT ...]  (runs into runs/study/VARIANT_sSEED)
# then: python eval/humanlike_study.py runs/study/*_s*
set -e
seed=${1:?usage: $0 SEED [VARIANT ...]}; shift
variants=${*:-plain lag delay limited noise effort table4 table4alive humanlike}
PY=${PYTHON:-python}
for v in $variants; do
  cfg=train/ppo.yaml
  case $v in
    plain) set -- ;;
    lag) set -- -s options.neuromuscular=true -s env.kwargs.max_torque=30.0 -s options.torque_scale=30.0 ;;
    delay) set -- -s options.delay=0.04 ;;
    limited) set -- -s "options.sensed=[phi, delta, phi_dot, delta_dot, psi, y_P, v]" -s "options.coarse={psi: 0.02, y_P: 0.05}" ;;
    noise) set -- -s "options.sensor_noise=[0.005, 0.005, 0.02, 0.05, 0.01, 0.02, 0.02, 0.0]" ;;
    effort) set -- -s env.kwargs.effort_reward=5.0 ;;
    table4) set -- -s "options.lqr_cost={schedule: true, keep_env_reward: true, alive_bonus: 0.0}" ;;
    # the same cost with 10 per second paid for riding (with none the cost exceeds what riding pays)
    table4alive) set -- -s "options.lqr_cost={schedule: true, keep_env_reward: true, alive_bonus: 10.0}" ;;
    humanlike) cfg=train/humanlike.yaml; set -- ;;
    *) echo "unknown variant $v" >&2; exit 2 ;;
  esac
  out=runs/study/${v}_s${seed}
  [ -e "$out/rider.npz" ] && { echo "$out exists, skipped"; continue; }
  echo "== $v seed $seed: $(date -u +%H:%M:%S)"
  nice -n 10 $PY train/ppo.py --config $cfg --out "$out" -s seed="$seed" "$@" --no-progress > "runs/study/${v}_s${seed}.log" 2>&1
done
