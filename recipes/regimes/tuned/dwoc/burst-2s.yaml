# dwoc tuned by `dct tune` (study run 20261224-201346-regime-burst-2s-dwoc-s0-79bfee): trial 14 of 16, seeded TPE (study seed 0).
# Objective on the TRAINING profiles x 2 random windows each, recipe channel: mean S_i
#   0.2084 (default 0.2659); no collision; worst CAV RMS jerk 0.216 m/s^3 <= 0.410
#   (1.2 x the default's).
# Tuned with --set algo=dwoc --set name=regime-burst-2s-dwoc --set algo.degraded=acc --set algo.fallback.name=acc --set algo.fallback.kp=0.1081 --set algo.fallback.kv=0.7632 --set algo.predecessors=2 --set algo.kp=1.031 --set algo.kv=0.2124 --set algo.ka=0.6078 --set algo.age_scale_ms=56.1 --set algo.loss_window_steps=22 --set algo.hop_decay=0.7365 --set algo.max_age_ms=468.6 (applied below: they chose the controller).
# Tuned fields: algo.predecessors, algo.kp, algo.kv, algo.ka, algo.age_scale_ms, algo.loss_window_steps, algo.hop_decay, algo.max_age_ms, algo.fallback.kp, algo.fallback.kv. Everything else is the source recipe's.
# Budget: reduced (PATH's regime studies ran 16 trials x 4 windows per training profile), numpy backend as the recipe says, one job at a time on a loaded 2-core machine:
#   dct tune recipes/regimes/burst-2s.yaml --set algo=dwoc --set name=regime-burst-2s-dwoc \
#     --set algo.degraded=acc --set algo.fallback.name=acc --set algo.fallback.kp=0.1081 --set algo.fallback.kv=0.7632 \
#     --set algo.predecessors=2 --set algo.kp=1.031 --set algo.kv=0.2124 --set algo.ka=0.6078 --set algo.age_scale_ms=56.1 \
#     --set algo.loss_window_steps=22 --set algo.hop_decay=0.7365 --set algo.max_age_ms=468.6 \
#     --trials 16 --episodes-per-profile 2 --time-budget 6m -j 1 --out recipes/regimes/tuned/dwoc/burst-2s.yaml
name: regime-burst-2s-dwoc-tuned
seed: 0
platoon: {radar: true}
leader:
  source: mixed
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  window_steps: 600
  random_offset: true
  synthetic: {count: 8, duration_s: 70.0}
sim: {backend: numpy, envs: 8}
channel:
  model: abstract
  max_age_ms: 500
  abstract:
    loss: {kind: gilbert-elliott, p_good_to_bad: 0.02, p_bad_to_good: 0.05, loss_good: 0.0, loss_bad: 1.0}
    delay: {kind: uniform, low_ms: 10, high_ms: 150}
algo:
  name: dwoc
  degraded: acc
  fallback: {name: acc, kp: 0.09386, kv: 1.059}
  predecessors: 1
  kp: 0.8531
  kv: 0.3925
  ka: 0.5887
  age_scale_ms: 232.9
  loss_window_steps: 8
  hop_decay: 0.7395
  max_age_ms: 474.3
train: {total_steps: 100000, gamma: 0.95, warmup_steps: 4000, batch_size: 256, updates_per_step: 1.0, shaping: dct,
  smooth_weight: 0.05}
eval:
  profiles: [i80_0400_veh2139, i80_0400_veh2441, i80_0400_veh368, i80_0400_veh232, i80_0400_veh2337, i80_0400_veh348]
  splits: [test]
  seeds: [0]
record: {every_step: true, checkpoint_every_steps: 20000}
