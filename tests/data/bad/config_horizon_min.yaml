space:
  horizon: {min: 1}
