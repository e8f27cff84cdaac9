"""What leaves a run: records (`record`), Rerun recordings (`viewer`, the one module that
speaks to Rerun) and drawings (`drawing`).
"""
