"""The Visual Kinematics Transformer, BCT and the point-set losses. Not built yet."""
