"""The Acrobot embedding (thesis 4.1.2): two virtual constraints and partial exact feedback linearization.

Work in progress; see docs/embedding.md.
"""
