# The tuning of the shipped default MPCC θ (src/vpbo/data/default_mpcc.json):
#   vpbo tune four_corners --planner mpcc --iterations 150 --workers 2 --seed 0 --config examples/mpcc_tuning.yaml
# Every θ races on four_corners and on the two further built-in tracks (a warm-up lap and two timed
# laps each); J is the worst of them on four_corners' scale (Ablation 1: lap time, boundary
# barrier), and a θ fails if any race fails.
objective:
  kind: ablation1
tracks: [oval, technical]
