"""The potential field: solved, sampled and followed (`potential`), and kept where a moving
world is (`world`).
"""
