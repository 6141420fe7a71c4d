laps:
  timed: 0
