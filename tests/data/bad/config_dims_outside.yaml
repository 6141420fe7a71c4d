space:
  dims: [{name: q_v, low: 1, high: 500}]
