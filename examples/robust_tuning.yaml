plants:
  - {mu_scale: 0.9}
  - {latency: 0.05}
