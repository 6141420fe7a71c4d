# The tuning of the shipped generic VPMPCC θ (src/vpbo/data/default_vpmpcc.json):
#   vpbo tune four_corners --iterations 100 --workers 2 --seed 5 --config examples/generic_tuning.yaml
# Every θ races on four_corners and on the further tracks below (warm-up lap and two timed laps
# each); J is the worst of them on four_corners' scale, and a θ fails if any race fails.
objective:
  kind: ablation1
tracks: [oval, technical, circuit_4]
