# The tuning of the shipped four_corners VPMPCC θ:
#   vpbo tune four_corners --iterations 200 --workers 2 --seed 3 --config examples/four_corners_tuning.yaml
# Ablation 1 (OFR without its trajectory-length term) ranks θ by lap time; every θ also races
# on two plants of ±10 % mass, J the worst of the three, and fails if any race fails.
objective:
  kind: ablation1
plants:
  - {mass_scale: 1.1}
  - {mass_scale: 0.9}
