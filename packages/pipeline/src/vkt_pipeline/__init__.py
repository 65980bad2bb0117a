"""The DVC stages, the vkt CLI, result records, tables and the Slurm launcher. Not built yet."""
