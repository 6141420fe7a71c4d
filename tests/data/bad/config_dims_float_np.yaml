space:
  fixed: {xi: -0.5}
