"""The pieces of scripts/make_results.py: measuring (runs and held-out maps) and rendering."""
