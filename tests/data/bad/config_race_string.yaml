race: fast
