wings: 2
