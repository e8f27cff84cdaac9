"""Scenes: the scene file and its checks (`files`), moving obstacles (`motion`), the
generators (`generate`, `hairpin`), exact host geometry (`geometry`), and scenes stacked into
the kernels' arrays (`arrays`).
"""
