"""Offline evaluation (inpainting) and performance benchmarks."""
