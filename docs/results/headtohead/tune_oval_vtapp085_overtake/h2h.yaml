laps: {warmup: 1, timed: 2}
start_from_default: true
opponents:
  - {kind: vtapp, scale: 0.85, gap: 1.0s}
overtake_space:
  - {name: max_curvature, low: 0.03, high: 0.3}
  - {name: brake_margin, low: 0.5, high: 5.0}
  - {name: speed_margin, low: 0.0, high: 1.0}
  - {name: hysteresis, low: 0.0, high: 0.3}
