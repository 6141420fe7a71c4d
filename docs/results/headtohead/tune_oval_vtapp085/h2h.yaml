laps: {warmup: 1, timed: 2}
start_from_default: true
opponents:
  - {kind: vtapp, scale: 0.85, gap: 1.0s}
