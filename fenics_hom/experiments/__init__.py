"""Experiments run from scene files (paper Sec. 4): their drivers, tables and plots."""
