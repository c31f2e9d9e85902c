"""The model's equations: damper laws, equations of motion, multiblade and harmonic-balance forms."""
