"""Action heads on kinematics tokens and head fitting. Not built yet."""
