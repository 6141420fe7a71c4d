optimizer:
  seed: abc
