optimizer:
  seed: 1.5
