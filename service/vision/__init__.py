"""Vision stages of the core chain (paper B section 2.1): background, foreground, target, tips."""
