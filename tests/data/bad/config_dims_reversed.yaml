space:
  dims: [{name: q_v, low: 5, high: 1}]
