"""Trials and their tables: the image-to-world conversion, one trial, the papers' protocol rules,
the runner that replays them set by set, campaigns over workers, and the result tables.
"""
