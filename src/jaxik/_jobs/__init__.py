"""The command line's jobs: the sweep, the bench, tracking and animation, with their
results folders, figures and rendering. Nothing here is kinematics or a solver: a job
calls the public API (`solve_batch`, `follow_batch`, `animate`) and writes what it saw."""
