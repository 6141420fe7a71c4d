objective:
  t_lb: .nan
