mass: 3.5
mass: 4.0
