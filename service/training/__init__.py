"""Offline training of the gnPN policy (paper Algorithm 1); never imported by the service."""
