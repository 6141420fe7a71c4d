space:
  horizon: {min: 2, max: 500}
