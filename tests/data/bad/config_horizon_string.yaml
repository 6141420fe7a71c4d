space:
  horizon: {min: two}
