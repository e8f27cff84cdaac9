"""The planners the default method escalates to: the shape planner (`shape`), the route
planner (`plan`), and the rail's follow-the-leader insertion (`rail`, `tip_path`, `insertion`).
"""
