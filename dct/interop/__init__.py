"""Faces for other libraries' APIs: PettingZoo."""
