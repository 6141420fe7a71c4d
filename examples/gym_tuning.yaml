# The shipped θ of the F1TENTH gym's car (src/vpbo/data/tuned/f1tenth_gym/default_vpmpcc.json):
#   vpbo tune four_corners --config examples/gym_tuning.yaml --iterations 60 --workers 2 --seed 1 --validate-laps 3 --validate-top 5
# Every θ races four_corners and the tracks below with the F1TENTH gym's car
# (vehicle f1tenth_gym), a warm-up lap and one timed lap each; J is the worst on four_corners' scale.
vehicle: f1tenth_gym
objective:
  kind: ablation1
laps: {warmup: 1, timed: 1}
tracks: [oval, technical, circuit_2, circuit_4, circuit_7]
start_from_default: true
