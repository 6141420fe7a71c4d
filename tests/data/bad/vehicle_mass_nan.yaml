mass: .nan
