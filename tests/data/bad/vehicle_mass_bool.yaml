mass: true
