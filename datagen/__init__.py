"""Dataset generators: episodes, harvesting 8-view masked renders for VCICN, export and checks."""
