"""Grasp policies: the policy interface, the grasp representations and their networks.

Policies receive a :class:`harness.contract.Observation` and never touch MuJoCo.
"""
