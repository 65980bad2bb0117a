"""Episode store, training samples, environment mixing and chain-consistent 2D augmentation. Not built yet."""
