"""The controller that steps a batch of scenes increment by increment (`controller`), its
settings (`settings`), the default starts (`start`) and what a run returns (`runs`).
"""
