# Every method on every regime of recipes/regimes/ (issue 32), judged on the 42-leader test split (each
# regime recipe has eval.splits [test]) beside its six training profiles. A `regime` value makes that
# regime's recipe the cell's base; the algo axis then replaces its algo section. Each regime's radio
# weight is in docs/results/regimes/ (`dct regimes weigh`).
# Methods, and what labels them in run names and tables:
#   classical, seeds 0-2 (evaluation only; the seed seeds the channel and traffic draws, as the learners'):
#     path-cacc-tuned  PATH retuned on the regime where `dct tune` has done it (recipes/regimes/tuned/: four
#                      regimes), the gains it found for the quickstart elsewhere (the gains the radio weights
#                      use); the tables say which ("tuned on this regime" / "quickstart-tuned gains")
#     acc-tuned        ACC retuned on headway-0.3 and headway-0.5 (recipes/regimes/tuned/acc/), the paper
#                      setting's gains elsewhere
#     ploeg-cacc-tuned, dwoc-tuned  retuned on the regime where `dct tune` has done it (recipes/regimes/tuned/
#                      ploeg-cacc/, .../dwoc/: the same four regimes and budget as the yardsticks', each study
#                      command in its file's header), the gains tuned in the paper setting elsewhere
#                      (recipes/paper/tuned/; "paper-tuned gains" in the tables)
#     dcacc-tuned      the gains tuned in the paper setting (recipes/paper/tuned/dcacc.yaml); retuned per regime
#                      it would be `dct tune recipes/regimes/<regime>.yaml --set algo=dcacc --set name=regime-<regime>-dcacc`
#   the yardsticks, at their default weights (as docs/results/yardsticks* run them): lqr-cacc, dmpc-cacc
#     lqr-cacc-tuned, dmpc-cacc-tuned  the yardsticks retuned on the regime where `dct tune` has done it
#                      (recipes/regimes/tuned/lqr-cacc/, .../dmpc-cacc/: the four regimes where the radio weighs
#                      most, at the reduced budget each file's header states; lqr-cacc in its kalman degraded
#                      mode, from LQR-CACC kalman's defaults), their default weights elsewhere ("untuned gains",
#                      ‡ in the matrices)
#   the references (not deployable: privileged information), seeds 0-2 like every other method (the seed
#     draws the lags in lag-0.2-0.8, and the initial gaps where platoon.init_gap_noise_m > 0, so the bound
#     is taken on the same episodes): oracle-lqr (every vehicle's true state) and oracle-preview (the
#     leader's whole future: the bound every "gap to bound" is measured against); both model each
#     follower with its own lag of the episode, so under lag-0.2-0.8's per-vehicle lags the bound holds
#   dct-marl-residual  the project's best DCT-MARL recipe (recipes/quickstart-dct.yaml's algo section:
#                      residual on PATH CACC c1 = 0), 300k steps x seeds 0-2
#   dct-marl-residual-lqr  the same recipe with lqr-cacc (default weights, kalman degraded mode) as the base
#                      it corrects and the correction bounded to +-0.3 m/s^2 (the recommended DCT-MARL's
#                      algo section): the learner's best chance to beat the yardstick it stands on, 300k steps
#                      x seeds 0-2
#   dec-marl           300k steps x seeds 0-2
#   leb-marl-100k, d3pg-100k  100k steps x seed 0 only: they trail everywhere today (a lower budget,
#                      labelled by the variant name in every run and table)
# 12 regimes x (11 classical and oracle x 3 + 3 learners x 3 + 2) = 528 cells, 132 of them trainings: far
# beyond 2 CPU cores; run it on Ray. The evaluation-only cells (classical and oracle) run without any
# training with --no-train; a later --resume without it runs the trainings and their evaluations.
#   dct sweep recipes/sweeps/regimes.yaml --dry-run    # validate and list the cells, run nothing
#   dct sweep recipes/sweeps/regimes.yaml --no-train --jobs 1   # the 396 evaluation-only cells
#   dct sweep --resume <sweep-id> --ray auto           # the trainings and their evaluations
#   dct report <sweep-id> --out docs/results/regimes-sweep
name: regimes
description: every method on every regime of recipes/regimes/ (short headway, long platoon, mixed lags, congested
  C-V2X, burst loss, large delay, combinations), test split
base: ../regimes/burst-2s.yaml
regimes:
  headway-0.5: ../regimes/headway-0.5.yaml
  headway-0.3: ../regimes/headway-0.3.yaml
  platoon-10: ../regimes/platoon-10.yaml
  platoon-20: ../regimes/platoon-20.yaml
  lag-0.2-0.8: ../regimes/lag-0.2-0.8.yaml
  cv2x-150: ../regimes/cv2x-150.yaml
  cv2x-300: ../regimes/cv2x-300.yaml
  burst-2s: ../regimes/burst-2s.yaml
  delay-100-300: ../regimes/delay-100-300.yaml
  headway-0.5-burst-2s: ../regimes/headway-0.5-burst-2s.yaml
  headway-0.3-delay-100-300: ../regimes/headway-0.3-delay-100-300.yaml
  headway-0.3-cv2x-300: ../regimes/headway-0.3-cv2x-300.yaml
algo_files:
  path-cacc-tuned:  # per regime: the file `dct tune` wrote for it, the quickstart's gains for the rest
    default: ../tuned/quickstart-path-cacc.yaml
    headway-0.3: ../regimes/tuned/headway-0.3.yaml
    burst-2s: ../regimes/tuned/burst-2s.yaml
    headway-0.3-delay-100-300: ../regimes/tuned/headway-0.3-delay-100-300.yaml
    headway-0.5-burst-2s: ../regimes/tuned/headway-0.5-burst-2s.yaml
  acc-tuned:
    default: ../paper/tuned/acc.yaml
    headway-0.3: ../regimes/tuned/acc/headway-0.3.yaml
    headway-0.5: ../regimes/tuned/acc/headway-0.5.yaml
  lqr-cacc-tuned:
    default: {name: lqr-cacc}
    headway-0.3-delay-100-300: ../regimes/tuned/lqr-cacc/headway-0.3-delay-100-300.yaml
    headway-0.3: ../regimes/tuned/lqr-cacc/headway-0.3.yaml
    headway-0.5-burst-2s: ../regimes/tuned/lqr-cacc/headway-0.5-burst-2s.yaml
    burst-2s: ../regimes/tuned/lqr-cacc/burst-2s.yaml
  dmpc-cacc-tuned:
    default: {name: dmpc-cacc}
    headway-0.3-delay-100-300: ../regimes/tuned/dmpc-cacc/headway-0.3-delay-100-300.yaml
    headway-0.3: ../regimes/tuned/dmpc-cacc/headway-0.3.yaml
    headway-0.5-burst-2s: ../regimes/tuned/dmpc-cacc/headway-0.5-burst-2s.yaml
    burst-2s: ../regimes/tuned/dmpc-cacc/burst-2s.yaml
  ploeg-cacc-tuned:
    default: ../paper/tuned/ploeg-cacc.yaml
    headway-0.3-delay-100-300: ../regimes/tuned/ploeg-cacc/headway-0.3-delay-100-300.yaml
    headway-0.3: ../regimes/tuned/ploeg-cacc/headway-0.3.yaml
    headway-0.5-burst-2s: ../regimes/tuned/ploeg-cacc/headway-0.5-burst-2s.yaml
    burst-2s: ../regimes/tuned/ploeg-cacc/burst-2s.yaml
  dwoc-tuned:
    default: ../paper/tuned/dwoc.yaml
    headway-0.3-delay-100-300: ../regimes/tuned/dwoc/headway-0.3-delay-100-300.yaml
    headway-0.3: ../regimes/tuned/dwoc/headway-0.3.yaml
    headway-0.5-burst-2s: ../regimes/tuned/dwoc/headway-0.5-burst-2s.yaml
    burst-2s: ../regimes/tuned/dwoc/burst-2s.yaml
  dcacc-tuned: ../paper/tuned/dcacc.yaml
  dct-marl-residual: ../quickstart-dct.yaml
  # the project's best learner recipe (the recommended DCT-MARL's algo section, recipes/sweeps/blackout-lqr-narrow-300k.yaml):
  # recipes/quickstart-dct.yaml's algo section on lqr-cacc at its default weights in its kalman degraded mode
  # (dCACC's tuned filter, as recipes/paper/tuned/lqr-cacc-kalman.yaml), its correction bounded to +-0.3 m/s^2
  # (at +-1.0 it made its base worse, docs/results/blackout)
  dct-marl-residual-lqr: {name: dct-marl, gate_fixes: true, own_speed: false, extrapolate_held: true,
                          residual: {range_mps2: 0.3, base: {name: lqr-cacc, degraded: kalman,
                                     kalman: {jerk_std_mps3: 8.256, maneuver_time_s: 12.82, gap_std_m: 0.0447,
                                              rel_speed_std_mps: 0.02718}}}}
  leb-marl-100k: {name: leb-marl}
  d3pg-100k: {name: d3pg}
axes:
  # seed first: a partial run has every regime at seed 0 before any at seed 1; the regimes where the radio
  # weighs >= 1.25 first, the long platoons (the dearest cells) last
  seed: [0, 1, 2]
  regime: [headway-0.3-delay-100-300, headway-0.3, headway-0.5-burst-2s, burst-2s, headway-0.3-cv2x-300, headway-0.5,
           cv2x-150, cv2x-300, delay-100-300, lag-0.2-0.8, platoon-10, platoon-20]
  algo: [oracle-preview, oracle-lqr, lqr-cacc, dmpc-cacc, lqr-cacc-tuned, dmpc-cacc-tuned, path-cacc-tuned, acc-tuned,
         ploeg-cacc-tuned, dwoc-tuned, dcacc-tuned, dct-marl-residual, dct-marl-residual-lqr, dec-marl, leb-marl-100k, d3pg-100k]
set:
  train.total_steps: 300000
algo_set:
  leb-marl-100k: {train.total_steps: 100000}
  d3pg-100k: {train.total_steps: 100000}
exclude:
  - {algo: [leb-marl-100k, d3pg-100k], seed: [1, 2]}
