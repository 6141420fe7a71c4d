# Settings of a tuning run on the real car (vpbo ask car-run --track venue.yaml --config car_tuning.yaml).
# The first proposal is the shipped generic θ; then a quasi-random design of 10, then the model.
# One warm-up lap from the standing start, then two timed laps; J is the worse timed lap.
start_from_default: true
optimizer: {n_initial: 10, seed: 0}
laps: {warmup: 1, timed: 2, aggregate: max}
