laps:
  timed: -1
