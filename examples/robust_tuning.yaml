# The tuning of the robust VPMPCC θ (examples/params/four_corners_vpmpcc_robust.json):
#   vpbo tune four_corners --config examples/robust_tuning.yaml --iterations 150 --workers 2 --seed 0
# Every θ races on the nominal plant and on the three below (μ −10 %, +50 ms latency, mass +10 %);
# J is the worst of the four (Ablation 1: lap time, boundary barrier), and a θ fails if any race fails.
objective:
  kind: ablation1
plants:
  - {mu_scale: 0.9}
  - {latency: 0.05}
  - {mass_scale: 1.1}
