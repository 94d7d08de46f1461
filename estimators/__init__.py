"""Bayesian estimators of the leader state (thesis Ch. 4) and observation wrappers."""
