space:
  dims: [{name: q_zz, low: 1, high: 2}]
