mu: 0
