objective:
  kind: fastest
