mass: heavy
