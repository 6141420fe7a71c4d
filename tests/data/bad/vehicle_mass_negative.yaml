mass: -3.7
