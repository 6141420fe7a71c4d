objective:
  kind: ofr
objective:
  kind: baseline
