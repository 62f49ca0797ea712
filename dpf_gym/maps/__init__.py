"""Maps: the paper's presets, the seeded random generator and MovingAI import."""
