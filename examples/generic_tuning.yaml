# The tuning of the shipped generic VPMPCC θ (src/vpbo/data/default_vpmpcc.json):
#   vpbo tune four_corners --iterations 100 --workers 2 --seed 5 --config examples/generic_tuning.yaml
# Every θ races on four_corners and on the further tracks below, each on the nominal plant and with
# μ −10 % (a warm-up lap from the standing start and one timed lap each); J is the worst of them on
# four_corners' scale, and a θ fails if any race fails.
objective:
  kind: ablation1
laps: {warmup: 1, timed: 1}
tracks: [oval, technical, circuit_2, circuit_6]
plants:
  - {mu_scale: 0.9}
